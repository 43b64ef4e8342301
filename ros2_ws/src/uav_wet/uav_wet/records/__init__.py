"""Records of runs: the central controller's experience files (:func:`read_experience`) and
recorded rosbag2 bags read back as episodes."""
from uav_wet.records.experience import read_experience

__all__ = ['read_experience']
