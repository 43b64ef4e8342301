"""The DDS settings of the nodes of this package: which Fast DDS profile file, which
discovery range (docs/ros2.md, "Security"); ``uav_wet_ros.node.run_node`` applies them before
rclpy creates the participant."""
from __future__ import annotations

from pathlib import Path

# Participant announcements every 1 s instead of Fast DDS's 3 s: a node joining a running
# system is discovered at once, not at the next announcement (the file says why).
FASTDDS_PROFILES = Path(__file__).with_name('fastdds_profiles.xml')
FASTDDS_PROFILES_ENV = 'FASTDDS_DEFAULT_PROFILES_FILE'
# Fast DDS 3 (Kilted) reads the first (and warns at the second), Fast DDS 2 (Jazzy) only the
# second.
PROFILE_VARS = (FASTDDS_PROFILES_ENV, 'FASTRTPS_DEFAULT_PROFILES_FILE')


def profile_var(env: dict[str, str]) -> str:
    """The profile-file variable the installed Fast DDS reads: Fast DDS 2 (the PyPI wheel
    ``ros-fastrtps``, or a sourced ROS 2 Humble, Iron or Jazzy) the old name."""
    from importlib import metadata
    try:
        metadata.version('ros-fastrtps')
        return PROFILE_VARS[1]
    except metadata.PackageNotFoundError:
        pass
    return PROFILE_VARS[1] if env.get('ROS_DISTRO') in ('humble', 'iron', 'jazzy') else \
        PROFILE_VARS[0]


# Discovery on this host only (LOCALHOST, the default) with every socket on 127.0.0.1: the
# file says why rmw_fastrtps's own LOCALHOST mode is not that.
FASTDDS_LOOPBACK = Path(__file__).with_name('fastdds_loopback.xml')
RANGE_ENV = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
QOS_FROM_XML_ENV = 'RMW_FASTRTPS_USE_QOS_FROM_XML'


def dds_environment(env: dict[str, str], var: str | None = None) -> dict[str, str]:
    """The DDS settings a node of this package runs with, from the environment ``env``:
    discovery range LOCALHOST (or unset) with Fast DDS and no profile of the user's becomes the
    loopback-only profile (``FASTDDS_LOOPBACK``, range SYSTEM_DEFAULT so that the rmw keeps its
    transports); otherwise the user's range, with ``FASTDDS_PROFILES`` unless the user gave a
    profile; with a shipped profile, ``RMW_FASTRTPS_USE_QOS_FROM_XML=1`` so that its reader
    memory policy holds. Returns the variables to set (the profile in ``var``, default
    :func:`profile_var`)."""
    out: dict[str, str] = {}
    fastdds = env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') in ('', 'rmw_fastrtps_cpp')
    if not any(env.get(name) for name in PROFILE_VARS):
        path = FASTDDS_PROFILES
        if fastdds and env.get(RANGE_ENV, 'LOCALHOST') in ('', 'LOCALHOST'):
            out[RANGE_ENV] = 'SYSTEM_DEFAULT'
            path = FASTDDS_LOOPBACK
        out[var or profile_var(env)] = str(path)
        if fastdds and not env.get(QOS_FROM_XML_ENV):
            out[QOS_FROM_XML_ENV] = '1'  # the profile's reader memory policy (it says why)
    return out
