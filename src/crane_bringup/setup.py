from setuptools import setup

package_name = 'crane_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name, package_name + '.cli', package_name + '.sweep'],
    package_data={package_name: ['templates/*.md']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Crane maintainers',
    maintainer_email='maintainers@users.noreply.overheadcrane.example',
    description='Entry point, batch commands and orchestration of the crane stack.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
)
