"""Start the processes of a :mod:`uav_wet_ros.system.graph` description and stop them cleanly.

What ``ros2 launch`` does for the launch files, for machines without the ROS 2 launch tools
(they are not on PyPI): each :class:`~uav_wet_ros.system.graph.NodeSpec` becomes the command line
of its installed executable (found through the ament index of a sourced workspace, else in the
colcon workspace beside this source tree), each process gets its own session, and
:meth:`System.stop` stops them one after the other with SIGINT. No rclpy here.
"""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import IO

from uav_wet.errors import UserError
from uav_wet_ros.system.graph import enclave, NodeSpec, PACKAGE, ros_literal

# ros2_ws/install when this package is used from its source tree (pip -e, colcon --symlink-install)
SOURCE_INSTALL = Path(__file__).resolve().parents[4] / 'install'


def executable(name: str, install: Path | None = None) -> Path:
    """Path of an installed node executable of ``uav_wet_ros``: ``<prefix>/lib/uav_wet_ros/<name>``
    with the prefix from the ament index (``AMENT_PREFIX_PATH``, set by a sourced
    ``install/setup.bash``), else ``ros2_ws/install/uav_wet_ros``; a clear error when the
    workspace is not built."""
    prefixes = []
    if install is not None:
        prefixes.append(Path(install) / PACKAGE)
    else:
        try:
            from ament_index_python.packages import get_package_prefix
            prefixes.append(Path(get_package_prefix(PACKAGE)))
        except (ImportError, LookupError, ValueError, OSError):  # not sourced, or not there
            pass
        prefixes.append(SOURCE_INSTALL / PACKAGE)
    for prefix in prefixes:
        path = prefix / 'lib' / PACKAGE / name
        if os.access(path, os.X_OK):
            return path
    raise UserError(f'{prefixes[-1] / "lib" / PACKAGE / name} is missing: build the ROS 2 '
                    'workspace first (make venv, or cd ros2_ws && ../.venv/bin/colcon build '
                    '--symlink-install)')


def command(spec: NodeSpec, install: Path | None = None, enclave_root: str = '') -> list[str]:
    """The command line that starts ``spec`` as ``ros2 launch`` would: the node name, the
    namespace, the SROS2 enclave under ``enclave_root`` (if given), the parameter files, then
    each parameter as ``-p name:=value``."""
    cmd = [str(executable(spec.executable, install)), '--ros-args', '-r', f'__node:={spec.name}']
    if enclave_root:
        cmd += ['--enclave', enclave(spec, enclave_root)]
    if spec.namespace:
        cmd += ['-r', f'__ns:=/{spec.namespace}']
    for f in spec.params_files:
        cmd += ['--params-file', f]
    for name, value in spec.parameters.items():
        cmd += ['-p', f'{name}:={ros_literal(value)}']
    return cmd


DOMAIN_IDS = range(0, 233)  # Fast DDS's port formula leaves 0..232 (ROS 2 advises 0..101)
RANDOM_DOMAINS = range(1, 102)


def domain_in_use(domain_id: int) -> bool:
    """Whether a DDS participant of this host holds domain ``domain_id``: the unicast discovery
    port of its first participant (7400 + 250 d + 10, RTPS 9.6.1.1) cannot be bound."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind(('127.0.0.1', 7410 + 250 * domain_id))
        except OSError:
            return True
    return False


def pick_domain(given: str | None) -> tuple[int, bool]:
    """``(domain id, chosen here)``: ``given`` (ROS_DOMAIN_ID or --domain-id) when set and
    valid, else a random one of 1..101 that no participant of this host uses (not a draw of any
    result: the system's own random source)."""
    import random
    if given not in (None, ''):
        try:
            d = int(given)
        except ValueError:
            d = -1
        if d not in DOMAIN_IDS:
            raise UserError(f'domain id {given!r}: allowed are the integers 0..232 (ROS 2 '
                            'advises 0..101)')
        return d, False
    choices = list(RANDOM_DOMAINS)
    random.SystemRandom().shuffle(choices)
    for d in choices:
        if not domain_in_use(d):
            return d, True
    raise UserError('every domain id 1..101 is in use on this host; pass --domain-id')


def ros_env(domain_id: int | None = None) -> dict[str, str]:
    """The environment for the nodes: loopback discovery unless the user chose otherwise
    (docs/ros2.md, "Security"), and ``domain_id`` when given."""
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    return env


RESTART_BACKOFF_S = (1.0, 30.0)  # the first restart's delay, doubling per restart, at most
STEADY_S = 60.0  # a node that ran this long before it exited starts again after the first delay


class System:
    """The running processes; :meth:`wait` until the main one ends, :meth:`stop` them all.
    The nodes named in ``restart`` start again when they exit (with any status but
    :data:`~uav_wet_ros.system.graph.CONFIG_STATUS`: refused parameters or files stay refused),
    after a delay that doubles with each restart in a row."""

    def __init__(self, cmds: dict[str, list[str]], env: dict[str, str] | None = None,
                 log_dir: str | Path | None = None, restart: set[str] | frozenset = frozenset()):
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, IO] = {}
        self.started = time.time()
        self.cmds, self.env, self.log_dir = dict(cmds), env, log_dir
        self.restart = set(restart)
        self.restarts: dict[str, int] = {}  # restarts in a row, per node
        self.since: dict[str, float] = {}  # monotonic start of each node's process
        self.due: dict[str, float] = {}  # node -> when it starts again
        try:
            for name, cmd in cmds.items():
                self.start(name, cmd, env, log_dir)
        except BaseException:
            self.stop()
            raise

    def start(self, name: str, cmd: list[str], env: dict[str, str] | None = None,
              log_dir: str | Path | None = None) -> None:
        """One more process (its output to ``log_dir/<name>.log`` when given; appended to when
        the node starts again)."""
        out = None
        if log_dir is not None:
            Path(log_dir).mkdir(parents=True, exist_ok=True)
            old = self.logs.pop(name, None)
            if old is not None:
                old.close()
            out = self.logs[name] = open(Path(log_dir) / f'{name}.log',
                                         'a' if name in self.procs else 'w')
        # Own session: a terminal's Ctrl-C reaches only the supervisor, which then stops each
        # node with SIGINT in order. SIGTERM when the supervisor dies, however it dies.
        self.procs[name] = subprocess.Popen(cmd, env=env, stdout=out,
                                            stderr=subprocess.STDOUT if out else None,
                                            start_new_session=True,
                                            preexec_fn=die_with_parent(os.getpid()))
        self.since[name] = time.monotonic()

    def wait(self, poll_s: float = 0.1, main: str = 'world') -> int:
        """Until process ``main`` exits (its status) or another node fails (that node's
        status); the nodes to restart start again meanwhile."""
        while True:
            code = self.check(main)
            if code is not None:
                return code
            time.sleep(poll_s)

    def check(self, main: str = 'world') -> int | None:
        """One look at the processes: ``main``'s status if it exited, a failed node's status
        (one line on stderr), else ``None``; a node to restart that exited is started again
        when its delay is over."""
        from uav_wet_ros.system.graph import CONFIG_STATUS

        code = self.procs[main].poll()
        if code is not None:
            return code
        now = time.monotonic()
        for name, proc in list(self.procs.items()):
            if name in self.due:
                if now >= self.due[name]:
                    del self.due[name]
                    self.start(name, self.cmds[name], self.env, self.log_dir)
                continue
            code = proc.poll()
            if code is None:
                continue
            if name in self.restart and code != CONFIG_STATUS:
                self._schedule(name, code, now)
            elif code != 0:
                print(f'uav-wet up: {name} exited with status {code}{self.why(name)}; '
                      'stopping the system', file=sys.stderr)
                return code
        return None

    def _schedule(self, name: str, code: int, now: float) -> None:
        if now - self.since.get(name, now) >= STEADY_S:
            self.restarts[name] = 0
        n = self.restarts[name] = self.restarts.get(name, 0) + 1
        first, most = RESTART_BACKOFF_S
        delay = min(first * 2 ** (n - 1), most)
        self.due[name] = now + delay
        print(f'uav-wet up: {name} exited with status {code}{self.why(name)}; starting it again '
              f'in {delay:g} s (restart {n} in a row)', file=sys.stderr)

    def why(self, name: str) -> str:
        """``: <the last error line of the node's log>`` where the log is a file (the
        manager's line that stops the system, if there is one), else ''."""
        f = self.logs.get(name)
        if f is None:
            return ''
        try:
            f.flush()
            with open(f.name, 'rb') as log:
                log.seek(0, os.SEEK_END)
                log.seek(max(0, log.tell() - 16384))
                lines = log.read().decode(errors='replace').splitlines()
        except OSError:
            return ''
        errors = [line for line in lines if '[ERROR]' in line or 'error:' in line]
        final = [line for line in errors if 'stopping the system' in line]  # the manager's
        return f': {(final or errors)[-1].strip()}' if errors else ''

    def stop(self, timeout_s: float = 12.0, settle_s: float = 0.3) -> dict[str, int | None]:
        """Stop the nodes one after the other (in start order): SIGINT, wait; SIGTERM if one
        does not stop in time, SIGKILL as the very last resort (reported).

        One at a time, with ``settle_s`` between, because Fast DDS 3.2 can deadlock a participant
        that is being destroyed while it processes another participant's departure (main thread
        in ``DomainParticipant::set_listener``, a receive thread in ``on_reader_discovery``).
        """
        codes: dict[str, int | None] = {}
        if any(p.poll() is not None for p in self.procs.values()):
            time.sleep(settle_s)  # a node just left: let the others digest it
        for name, proc in self.procs.items():
            if proc.poll() is not None:
                codes[name] = proc.returncode
                continue
            codes[name] = stop_process(proc, name, timeout_s)
            time.sleep(settle_s)
        for f in self.logs.values():
            f.close()
        return codes


def die_with_parent(parent: int, sig: int = signal.SIGTERM):
    """A ``preexec_fn`` that gives the child ``sig`` when the thread that started it ends
    (Linux ``PR_SET_PDEATHSIG``; SIGKILL or a closed terminal leave no supervisor to stop the
    nodes), and ``sig`` at once if ``parent`` has already gone. Elsewhere: nothing (the nodes
    also watch their parent themselves, :class:`uav_wet_ros.node.Stopper`)."""
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        prctl = libc.prctl
    except (OSError, AttributeError):
        return None

    def child() -> None:
        if prctl(1, int(sig), 0, 0, 0) == 0 and os.getppid() != parent:  # 1: PR_SET_PDEATHSIG
            os.kill(os.getpid(), sig)

    return child


def stop_process(proc: subprocess.Popen, name: str, timeout_s: float = 10.0) -> int | None:
    """SIGINT to the process group and wait; then SIGTERM; then SIGKILL (reported on stderr).
    Returns the exit status (``None`` after SIGKILL)."""
    for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 5.0)):  # nodes: 10 s
        _signal(proc, sig)
        try:
            return proc.wait(wait_s)
        except subprocess.TimeoutExpired:
            print(f'uav-wet up: {name} (pid {proc.pid}) did not stop {wait_s:g} s after '
                  f'{signal.Signals(sig).name}', file=sys.stderr)
    _signal(proc, signal.SIGKILL)
    proc.wait()
    print(f'uav-wet up: {name} (pid {proc.pid}) killed', file=sys.stderr)
    return None


def _signal(proc: subprocess.Popen, sig: int) -> None:
    """``sig`` to the node's process group; SIGCONT after it, so that a stopped node (SIGSTOP,
    a debugger's) takes its stop too."""
    try:
        os.killpg(proc.pid, sig)
        if sig != signal.SIGKILL:
            os.killpg(proc.pid, signal.SIGCONT)
    except ProcessLookupError:
        pass
