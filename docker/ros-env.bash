# Sourced by every bash in the image (BASH_ENV): the image's ROS 2 Jazzy, where it has one,
# unless a ROS environment is already set up. On the PyPI-wheel base there is none and
# ./crane uses its venv's wheels.
if [ -z "${AMENT_PREFIX_PATH:-}" ] && [ -f /opt/ros/jazzy/setup.bash ]; then
  # shellcheck disable=SC1091
  source /opt/ros/jazzy/setup.bash
fi
