"""uav-wet: on-demand wireless energy transfer by a team of UAVs (core, no ROS)."""
__version__ = '0.1.0'
