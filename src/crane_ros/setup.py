from setuptools import setup

package_name = 'crane_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Crane maintainers',
    maintainer_email='maintainers@users.noreply.overheadcrane.example',
    description='ROS 2 nodes of the crane stack.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={'console_scripts': [
        'crane_plant = crane_ros.plant_node:main',
        'crane_sensors = crane_ros.sensor_node:main',
        'crane_estimator = crane_ros.estimator_node:main',
        'crane_controller = crane_ros.controller_node:main',
        'crane_recorder = crane_ros.recorder_node:main',
        'crane_drive_emulator = crane_ros.drive_emulator_node:main',
    ]},
)
