"""Benchmarks of the ROS 2 system (``uav-wet bench ros|distributed|floor|record|view|soak``):
the system started as a user starts it, timed from the nodes' own statistics."""
