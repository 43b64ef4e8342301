"""ROS 2 nodes of uav-wet."""
