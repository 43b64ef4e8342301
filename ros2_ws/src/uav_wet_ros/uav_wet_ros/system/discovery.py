"""``uav-wet discovery-server``: Fast DDS's discovery server, for hosts whose network carries
no multicast (DDS's own discovery multicasts to 239.255.0.1). The PyPI wheels install it beside
Python as ``fast-discovery-server``, without the ``fastdds`` tool that normally starts it; this
starts it with the wheels' libraries. Every node of every host then runs with
``ROS_DISCOVERY_SERVER=ADDRESS:PORT`` (``uav-wet up`` passes its environment on) and finds the
others through the server; the data itself still goes from host to host directly."""
from __future__ import annotations

import argparse
import ipaddress
import os
from pathlib import Path
import shutil
import sys
import sysconfig

from uav_wet.errors import UserError

HELP = "Run Fast DDS's discovery server, for hosts whose network carries no multicast."
PORT = 11811  # Fast DDS's default discovery server port
SERVER_COMMAND = '42'  # Fast DDS 3's server binary takes the fastdds tool's command index first


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--address', default='0.0.0.0',
                   help='the IPv4 address it listens on (default 0.0.0.0: every interface)')
    p.add_argument('--port', type=int, default=PORT, help=f'its UDP port (default {PORT})')
    p.add_argument('--server-id', type=int, default=0,
                   help="its position in ROS_DISCOVERY_SERVER's list (default 0)")


def server_command(address: str, port: int, server_id: int) -> tuple[list[str], dict[str, str]]:
    """The server's command line and environment (the wheels' libraries on the library
    path); a clear error for a bad address, port or id, or no server binary."""
    try:
        ipaddress.IPv4Address(address)
    except ValueError:
        raise UserError(f'--address {address!r}: an IPv4 address (e.g. 192.168.1.10, or 0.0.0.0 '
                        'for every interface)') from None
    if not 1 <= port <= 65535:
        raise UserError(f'--port {port}: a UDP port is 1..65535')
    if not 0 <= server_id <= 255:
        raise UserError(f'--server-id {server_id}: allowed 0..255')
    exe = Path(sys.executable).parent / 'fast-discovery-server'
    if not exe.exists():
        found = shutil.which('fast-discovery-server')
        if found is None:
            raise UserError('no fast-discovery-server beside Python or on PATH (it comes with '
                            "the Fast DDS wheels of requirements-*.txt; a sourced ROS 2 has "
                            "'fastdds discovery')")
        exe = Path(found)
    purelib = Path(sysconfig.get_paths()['purelib'])
    libs = [str(Path(sys.prefix) / 'lib'), *map(str, sorted(purelib.glob('ros_fast*.libs')))]
    env = dict(os.environ)
    if env.get('LD_LIBRARY_PATH'):
        libs.append(env['LD_LIBRARY_PATH'])
    env['LD_LIBRARY_PATH'] = os.pathsep.join(libs)
    first = [SERVER_COMMAND] if _fast_dds_3() else []
    return [str(exe), *first, '-i', str(server_id), '-l', address, '-p', str(port)], env


def _fast_dds_3() -> bool:
    from importlib import metadata
    try:
        return int(metadata.version('ros-fastdds').split('.')[0]) >= 3
    except metadata.PackageNotFoundError:
        return False


def run(args: argparse.Namespace) -> int:
    argv, env = server_command(args.address, args.port, args.server_id)
    shown = '<this host>' if args.address == '0.0.0.0' else args.address
    print(f'uav-wet discovery-server: server {args.server_id} on {args.address}:{args.port}; on '
          f'every host: export ROS_DISCOVERY_SERVER={shown}:{args.port} (the ros2 CLI also '
          'wants ROS_SUPER_CLIENT=true)', file=sys.stderr, flush=True)
    os.execve(argv[0], argv, env)  # the server itself takes Ctrl-C from here
    return 0  # not reached
