"""``uav-wet bench cli-soak``: a realtime system (``uav-wet up``: the world at 10 slots/s, greedy
agents, a recording controller, the system manager) hammered with ``ros2`` CLI calls for
``--minutes`` (default 30), one after the other: node list, topic list, node info, an echo of
``/iot/hoe`` and of ``/diagnostics``, param get, lifecycle get, service list.

Reports every call's count, failures and time, and the freezes: a node the system manager
lost (no heartbeat for its ``heartbeat_timeout``, from its log) with the manager's reaction
(restart, or the system stopped); the target is no freeze. Every ``--rejoin-every-min``
(default 5) UAV 1's agent is killed (SIGKILL) and started again by the supervisor: how long its
new process takes from start to its first command (discovery of the running system, the
manager's configure and activate) is the joining time the announcement period is for.
``--log-dir`` keeps the nodes' logs. ``--announce-s`` runs the nodes and the CLI with another
Fast DDS announcement period than the shipped profiles' (a copy of the profile in a temporary
folder, its lease duration at least 3 periods), to compare. Needs the ``ros2`` command line on
PATH (``make ros2cli && . .ros2cli/env.sh``)."""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import tempfile
import time

from uav_wet.errors import UserError
from uav_wet.paths import REPO
from uav_wet_ros.bench.system import _read_json
from uav_wet_ros.system.supervisor import ros_env, System
from uav_wet_ros.system.up import commands, Config

CALLS = (
    ('node list', ['node', 'list']),
    ('topic list', ['topic', 'list']),
    ('node info', ['node', 'info', '/world_sim']),
    ('echo hoe', ['topic', 'echo', '--once', '/iot/hoe', 'std_msgs/msg/Float64MultiArray',
                  '--field', 'data']),
    ('param get', ['param', 'get', '/world_sim', 'rate']),
    ('lifecycle get', ['lifecycle', 'get', '/world_sim']),
    ('echo diagnostics', ['topic', 'echo', '--once', '/diagnostics',
                          'diagnostic_msgs/msg/DiagnosticArray', '--field', 'header']),
    ('service list', ['service', 'list']),
)
CALL_TIMEOUT_S = 30.0
LEASE_S, ANNOUNCE_S = 3, 1.0  # the shipped profiles' lease duration and announcement period
FIRST_COMMAND = re.compile(r'first command \(slot \d+\) ([\d.]+) s after process start')


def _profile(tmp: Path, announce_s: float) -> dict[str, str]:
    """The environment that gives nodes and CLI the shipped profiles with another
    announcement period."""
    from uav_wet_ros.wire import dds

    env = dds.dds_environment(dict(os.environ))
    var = dds.profile_var(dict(os.environ))
    src = Path(env.get(var) or dds.FASTDDS_LOOPBACK)
    text = src.read_text()
    sec, nsec = int(announce_s), int(round((announce_s - int(announce_s)) * 1e9))
    lease = max(LEASE_S, int(math.ceil(3 * announce_s)))  # 3 announcements per lease at least
    text, m = re.subn(r'<leaseDuration>\s*<sec>\d+</sec>\s*</leaseDuration>',
                      f'<leaseDuration><sec>{lease}</sec></leaseDuration>', text)
    text, n = re.subn(r'<leaseAnnouncement>\s*<sec>\d+</sec>\s*<nanosec>\d+</nanosec>\s*'
                      r'</leaseAnnouncement>',
                      f'<leaseAnnouncement><sec>{sec}</sec><nanosec>{nsec}</nanosec>'
                      '</leaseAnnouncement>', text)
    if n != 1 or m != 1:
        raise UserError(f'{src}: no leaseAnnouncement or leaseDuration to change')
    out = tmp / src.name
    out.write_text(text)
    return {**env, var: str(out)}


def bench_cli_soak(args: argparse.Namespace | None = None) -> dict:
    if shutil.which('ros2') is None:
        raise UserError('bench cli-soak needs the ros2 command line on PATH (make ros2cli && '
                        '. .ros2cli/env.sh, or a sourced ROS 2)')
    params_file = str(Path(getattr(args, 'params', None)
                           or REPO / 'params' / 'paper_test.yaml').resolve())
    minutes = float(getattr(args, 'minutes', 30.0) or 30.0)
    announce = getattr(args, 'announce_s', None)
    log_dir = getattr(args, 'log_dir', '') or ''
    rejoin_every = float(getattr(args, 'rejoin_every_min', 5.0) or 0.0)
    if rejoin_every < 0:
        raise UserError(f'--rejoin-every-min {rejoin_every}: allowed 0 (never) or more')
    if announce is not None and not 0.05 <= float(announce) <= 30.0:
        raise UserError(f'--announce-s {announce}: allowed 0.05 .. 30 s')
    env = ros_env(os.getpid() % 100 + 1 if 'ROS_DOMAIN_ID' not in os.environ else None)
    with tempfile.TemporaryDirectory(prefix='uav-wet-bench-cli-soak-') as tmp:
        tmp = Path(tmp)
        if announce is not None:
            env.update(_profile(tmp, float(announce)))
        cfg = Config(params_file=params_file, policy='greedy', mode='realtime',
                     seed=int(getattr(args, 'seed', 0) or 0),
                     experience=str(tmp / 'experience.uwx'), stats_dir=str(tmp / 'stats'),
                     controller_params=['experience_segment_mb:=8', 'experience_keep:=1'])
        logs = Path(log_dir) if log_dir else tmp / 'logs'
        logs.mkdir(parents=True, exist_ok=True)
        system = System(commands(cfg), env, logs,
                        restart={'uav0', 'uav1', 'controller'})
        calls = {name: {'calls': 0, 'failed': 0, 'timed_out': 0, 'seconds': 0.0}
                 for name, _ in CALLS}
        failures: list[str] = []
        stopped = None
        kills, kill_times = 0, []
        start = time.monotonic()
        try:
            _wait_running(tmp, system)
            k = 0
            while time.monotonic() < start + 60.0 * minutes:
                if system.check() is not None:  # the world or a node that failed
                    stopped = round(time.monotonic() - start, 1)
                    break
                agent = system.procs['uav1']
                if (rejoin_every and agent.poll() is None
                        and time.monotonic() > start + 60.0 * rejoin_every * (kills + 1)):
                    kills += 1
                    agent.send_signal(signal.SIGKILL)  # started again by check()
                    kill_times.append(round(time.monotonic() - start, 1))
                name, argv = CALLS[k % len(CALLS)]
                k += 1
                c = calls[name]
                t0 = time.monotonic()
                code, out, hung = _call(['ros2', *argv], env)
                if hung:
                    c['timed_out'] += 1
                    failures.append(f'{name} at {t0 - start:.0f} s: no answer in '
                                    f'{CALL_TIMEOUT_S:g} s; where it waited: {out}')
                elif code != 0:
                    c['failed'] += 1
                    failures.append(f'{name} at {t0 - start:.0f} s: status {code}: {out}')
                c['calls'] += 1
                c['seconds'] += time.monotonic() - t0
        finally:
            elapsed = time.monotonic() - start
            world = _read_json(tmp / 'stats' / 'world.json')
            manager = _read_json(tmp / 'stats' / 'manager.json')
            system.stop()
            try:  # the CLI's daemon of this domain, which the first call started
                subprocess.run(['ros2', 'daemon', 'stop'], env=env, capture_output=True,
                               timeout=30)
            except subprocess.TimeoutExpired:
                pass
            log = _text(logs / 'manager.log')
            agent = _text(logs / 'uav1.log')
    joins = [float(x) for x in FIRST_COMMAND.findall(agent)]
    lost = re.findall(r'\] (\S+): no heartbeat for ([\d.]+) s: ?([^\n]*)', log)
    freezes = [{'node': n, 'silent_s': float(s), 'reaction': r.strip() or 'reported'}
               for n, s, r in lost]
    for c in calls.values():
        c['mean_s'] = round(c['seconds'] / c['calls'], 3) if c['calls'] else None
        c['seconds'] = round(c['seconds'], 1)
    return {'benchmark': 'cli-soak', 'params': params_file, 'mode': 'realtime', 'rate': 10.0,
            'minutes': round(elapsed / 60.0, 2),
            'announce_s': float(announce) if announce is not None else ANNOUNCE_S,
            'lease_s': LEASE_S if announce is None else max(LEASE_S,
                                                            math.ceil(3 * float(announce))),
            'cli_calls': sum(c['calls'] for c in calls.values()), 'by_call': calls,
            'failed_calls': sum(c['failed'] + c['timed_out'] for c in calls.values()),
            'failures': failures[:20], 'freezes': len(freezes), 'freeze_events': freezes,
            'system_stopped_after_s': stopped,
            'episodes': world.get('episodes_done'), 'world_faults': world.get('faults'),
            'manager': manager.get('nodes'),
            'first_command_s': joins[:1], 'agent_kills': kills,
            'agent_killed_at_s': kill_times,
            'rejoin_first_command_s': joins[1:],
            'rejoin_max_s': max(joins[1:]) if joins[1:] else None,
            'machine_cpus': os.cpu_count(),
            'targets': {'freezes': 0}}


def _call(argv: list[str], env: dict[str, str]) -> tuple[int, str, bool]:
    """One CLI call: (status, the end of its output, whether it hung). A call that does not
    answer within ``CALL_TIMEOUT_S`` gets SIGINT, so that its Python traceback says where it
    waited, then SIGKILL."""
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        out, err = proc.communicate(timeout=CALL_TIMEOUT_S)
        return proc.returncode, (err or out).strip()[-200:], False
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        try:
            out, err = proc.communicate(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
        frames = re.findall(r'File "([^"]+)", line (\d+), in (\S+)', err or '')
        where = ' <- '.join(f'{Path(f).name}:{n} {fn}' for f, n, fn in frames[::-1][:6])
        return proc.returncode, where or (err or '').strip()[-200:], True


def _text(path: Path) -> str:
    return path.read_text(errors='replace') if path.exists() else ''


def _wait_running(tmp: Path, system: System, timeout_s: float = 120.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        nodes = _read_json(tmp / 'stats' / 'manager.json').get('nodes') or {}
        if nodes and all(n.get('level') == 'OK' for n in nodes.values()):
            return
        if any(p.poll() is not None for p in system.procs.values()):
            raise UserError(f'a node of the cli-soak stopped at start; logs in {tmp / "logs"}')
        time.sleep(0.5)
    raise UserError(f'the system did not come up within {timeout_s:g} s')
