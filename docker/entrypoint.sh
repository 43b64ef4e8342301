#!/bin/bash
# Source ROS 2 and the uav-wet workspace, then run the container's command.
set -e
source "/opt/ros/${ROS_DISTRO}/setup.bash"
source /uav-wet/ros2_ws/install/setup.bash
exec "$@"
