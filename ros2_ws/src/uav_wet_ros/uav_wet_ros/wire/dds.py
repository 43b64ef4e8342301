"""The DDS settings of the nodes of this package: which Fast DDS profile file, which
discovery range (docs/ros2.md, "Security"); ``uav_wet_ros.node.run_node`` applies them before
rclpy creates the participant."""
from __future__ import annotations

from pathlib import Path

from uav_wet.errors import UserError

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


DISCOVERY = ('localhost', 'subnet')  # uav-wet up --discovery


def interface_address(name: str) -> str:
    """The IPv4 address of network interface ``name`` (a clear error naming the interfaces
    there are, if it has none)."""
    import fcntl
    import socket
    import struct

    names = [n for _, n in socket.if_nameindex()]
    if name not in names:
        raise UserError(f'--interface {name!r}: no such network interface here; there are: '
                        f'{", ".join(names)}')
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            raw = fcntl.ioctl(sock.fileno(), 0x8915,  # SIOCGIFADDR
                              struct.pack('256s', name.encode()[:15]))
        except OSError as exc:
            raise UserError(f'--interface {name!r}: it has no IPv4 address ({exc.strerror})') \
                from None
    return socket.inet_ntoa(raw[20:24])


def interface_profile(address: str) -> str:
    """The shipped profile (``FASTDDS_PROFILES``: its discovery timing and memory policies)
    with UDPv4 on ``address`` only as the participants' transport: discovery and data go over
    that interface, nothing over loopback or shared memory."""
    import re

    text = FASTDDS_PROFILES.read_text()
    text = text.replace('<profiles>', f"""<profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>uav_wet_interface</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>{address}</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>""", 1)
    text, n = re.subn(r'(<participant [^>]*>\s*<rtps>)', r"""\1
        <userTransports>
          <transport_id>uav_wet_interface</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>""", text, count=1)
    if n != 1:
        raise UserError(f'{FASTDDS_PROFILES}: no participant profile to extend')
    return text


def discovery_environment(env: dict[str, str], discovery: str | None, interface: str = '',
                          folder: Path | None = None) -> dict[str, str]:
    """The variables ``uav-wet up --discovery`` sets for its nodes: ``localhost`` (the
    default: this host only, :func:`dds_environment`), ``subnet`` (every non-loopback
    interface, multicast discovery: Fast DDS's own, with the shipped timing), or with
    ``interface`` one network interface (a profile written into ``folder``)."""
    if discovery is not None and discovery not in DISCOVERY:
        raise UserError(f'--discovery {discovery!r}: allowed: {", ".join(DISCOVERY)}')
    if interface:
        if discovery == 'localhost':
            raise UserError('--interface: only with --discovery subnet (localhost stays on '
                            'this host)')
        discovery = 'subnet'
    if discovery is None:
        return {}
    if discovery == 'localhost':
        return {RANGE_ENV: 'LOCALHOST'}
    out = {RANGE_ENV: 'SUBNET'}
    if interface:
        if folder is None:
            raise ValueError('an interface profile needs a folder to be written to')
        path = Path(folder) / 'fastdds_interface.xml'
        path.write_text(interface_profile(interface_address(interface)))
        var = profile_var(env)
        out.update({var: str(path), QOS_FROM_XML_ENV: '1'})
        other = [v for v in PROFILE_VARS if v != var and env.get(v)]
        for v in other:
            out[v] = str(path)
    return out
