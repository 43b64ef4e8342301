"""Several "hosts" on one machine: Linux network namespaces joined by veth pairs to a bridge on
a private test subnet, for the multihost tests and ``uav-wet bench distributed --hosts``.

Each host is a namespace with ``eth0`` at ``SUBNET.<k+1>/24`` and loopback; the bridge lives in
a namespace of its own (it floods no multicast when ``multicast`` is false: DDS's own discovery
then finds nothing and a discovery server is needed). A command runs on host ``k`` with a host
name and a /dev/shm of its own: Fast DDS meets the participants of one host name through
shared memory, not the network, and Ray keeps its object store there. Nothing reaches the
machine's own network; :meth:`Hosts.close` removes every namespace. Needs root and iproute2.
"""
from __future__ import annotations

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys

SUBNET = '10.213.7'  # a private test subnet, inside the namespaces only


class NetnsUnavailableError(RuntimeError):
    """Network namespaces cannot be made here (not root, no iproute2, no veth or bridge)."""


def _ip(*args: str) -> None:
    r = subprocess.run(['ip', *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise NetnsUnavailableError(f'ip {" ".join(args)}: {r.stderr.strip()}')


def address(k: int) -> str:
    """Host ``k``'s address on the test subnet."""
    return f'{SUBNET}.{k + 1}'


class Hosts:
    """``n`` hosts (see the module docstring); a context manager that makes and removes them."""

    def __init__(self, n: int, multicast: bool = True, env: dict[str, str] | None = None):
        self.n, self.multicast = n, multicast
        self.tag = f'uw{os.getpid() % 100000}'
        self.hub = f'{self.tag}hub'
        self.names = [f'{self.tag}h{k}' for k in range(n)]
        self.made: list[str] = []
        self.env = dict(os.environ if env is None else env)

    def __enter__(self) -> Hosts:
        self.make()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def make(self) -> None:
        """Make the namespaces; :class:`NetnsUnavailableError` (all made so far removed) when this
        machine cannot."""
        if os.geteuid() != 0 or shutil.which('ip') is None:
            raise NetnsUnavailableError('network namespaces need root and iproute2 (ip)')
        try:
            self._make()
        except NetnsUnavailableError:
            self.close()
            raise

    def _make(self) -> None:
        _ip('netns', 'add', self.hub)
        self.made.append(self.hub)
        _ip('-n', self.hub, 'link', 'add', 'br0', 'type', 'bridge', 'mcast_snooping', '0')
        _ip('-n', self.hub, 'link', 'set', 'br0', 'up')
        for k, ns in enumerate(self.names):
            _ip('netns', 'add', ns)
            self.made.append(ns)
            a, b = f'{self.tag}a{k}', f'{self.tag}b{k}'
            _ip('link', 'add', a, 'netns', ns, 'type', 'veth', 'peer', 'name', b, 'netns',
                self.hub)
            _ip('-n', ns, 'link', 'set', a, 'name', 'eth0')
            _ip('-n', ns, 'addr', 'add', f'{address(k)}/24', 'dev', 'eth0')
            _ip('-n', ns, 'link', 'set', 'eth0', 'up')
            _ip('-n', ns, 'link', 'set', 'lo', 'up')
            _ip('-n', ns, 'route', 'add', 'default', 'dev', 'eth0')
            _ip('-n', self.hub, 'link', 'set', b, 'master', 'br0')
            _ip('-n', self.hub, 'link', 'set', b, 'up')
            if not self.multicast:  # the bridge carries no multicast (DDS discovery's)
                r = subprocess.run(['ip', 'netns', 'exec', self.hub, 'bridge', 'link', 'set',
                                    'dev', b, 'mcast_flood', 'off'], capture_output=True,
                                   text=True)
                if r.returncode != 0:
                    raise NetnsUnavailableError(f'bridge link set mcast_flood off: '
                                           f'{r.stderr.strip()}')

    def pids(self, k: int) -> list[int]:
        """The processes running on host ``k`` (daemons such as Ray's included)."""
        r = subprocess.run(['ip', 'netns', 'pids', self.names[k]], capture_output=True,
                           text=True)
        return [int(p) for p in r.stdout.split()]

    def kill(self, k: int) -> int:
        """SIGKILL every process on host ``k``, as if the machine lost power; how many."""
        pids = self.pids(k)
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        return len(pids)

    def close(self) -> None:
        """Kill what still runs on the hosts, then remove the namespaces."""
        for k, ns in enumerate(self.names):
            if ns in self.made:
                self.kill(k)
        for ns in reversed(self.made):
            subprocess.run(['ip', 'netns', 'del', ns], capture_output=True)
        self.made = []

    def command(self, k: int, *cmd: str) -> list[str]:
        """``cmd`` as run on host ``k``: in its network namespace, with its own host name and
        /dev/shm."""
        return ['ip', 'netns', 'exec', self.names[k], 'unshare', '--uts', 'sh', '-c',
                'hostname "$0" && mount -t tmpfs -o size=1g tmpfs /dev/shm && exec "$@"',
                self.names[k], *cmd]

    def run(self, k: int, *cmd: str, log: Path, env: dict | None = None) -> subprocess.Popen:
        """Start ``cmd`` on host ``k``, its output to ``log``."""
        return subprocess.Popen(self.command(k, *cmd), stdout=log.open('w'),
                                stderr=subprocess.STDOUT, env={**self.env, **(env or {})})

    def call(self, k: int, *cmd: str, timeout: float = 120.0,
             env: dict | None = None) -> subprocess.CompletedProcess:
        """Run ``cmd`` on host ``k`` to its end; its output captured."""
        return subprocess.run(self.command(k, *cmd), capture_output=True, text=True,
                              timeout=timeout, env={**self.env, **(env or {})})

    def up(self, k: int, *args: str, log: Path, env: dict | None = None) -> subprocess.Popen:
        """``uav-wet up ARGS`` on host ``k``."""
        return self.run(k, sys.executable, '-m', 'uav_wet.cli', 'up', *args, log=log, env=env)


def stop(proc: subprocess.Popen, timeout: float = 30.0) -> int:
    """SIGINT (Ctrl-C) to ``proc``, SIGKILL after ``timeout`` s; its exit status."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()
