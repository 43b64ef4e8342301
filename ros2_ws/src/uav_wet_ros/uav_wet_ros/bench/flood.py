"""``uav-wet bench flood``: what a local flooder costs a realtime system.

``uav-wet up --mode realtime`` (``rate`` slots/s, the baseline ``--policy``, greedy by default)
runs through three phases of whole episodes, each at least ``--flood-seconds`` long: *clean*,
*observation flood* (one local process publishes forged observations on ``/uav0/observation``
as fast as it can) and *command flood* (the same on ``/uav0/command``, latched, as an agent's
writer is). For each phase: the slot rate, the commands missing per UAV (the world applied
hover, WET off) and the flooder's rate. Then the *oversized* phase: forged 50 MB arrays on both
topics, and the world's and UAV 0's agent's resident memory before and after.

Targets: the targeted UAV misses at most 5 % of the slots under the observation flood; under
the command flood the slot rate stays at >= 80 % of the clean one and no UAV misses more than
5 %; resident memory within +10 % after the oversized arrays.

The flooder is this module run as a program (``python -m uav_wet_ros.bench.flood TOPIC QOS
BYTES``): it publishes until SIGINT and prints ``{"sent": n, "seconds": s}``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

from uav_wet.errors import UserError
from uav_wet.paths import REPO
from uav_wet_ros.bench.record import rss_mb
from uav_wet_ros.bench.system import _read_json
from uav_wet_ros.system.supervisor import ros_env, System
from uav_wet_ros.system.up import commands, Config

BIG_BYTES = 50 * 2**20  # the oversized forged arrays
TARGETS = {'observation_flood_missing_pct': 5.0, 'command_flood_slot_rate_ratio': 0.8,
           'command_flood_missing_pct': 5.0, 'rss_growth_pct': 10.0}


def _episode_end(stats: Path, after: int, timeout_s: float, system: System) -> tuple[dict, float]:
    """The world's statistics once ``episodes_done`` exceeds ``after``, and when that was."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        s = _read_json(stats)
        if s.get('episodes_done', 0) > after:
            return s, time.monotonic()
        if any(p.poll() is not None for p in system.procs.values()):
            raise UserError(f'a node of the bench stopped; logs in {stats.parent.parent / "logs"}')
        time.sleep(0.02)
    raise UserError(f'no episode ended within {timeout_s} s')


def _flooder(topic: str, qos: str, size: int, env: dict) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'uav_wet_ros.bench.flood', topic, qos,
                             str(size)], env=env, stdout=subprocess.PIPE, text=True,
                            start_new_session=True)


def _stop_flooder(proc: subprocess.Popen) -> dict:
    proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    try:
        return json.loads(out.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return {}


def bench_flood(args: argparse.Namespace | None = None) -> dict:
    from uav_wet.params import load_params

    given = getattr(args, 'params', None)
    params_file = str(Path(given or REPO / 'params' / 'paper_test.yaml').resolve())
    params = load_params(params_file)
    n, slots = params.scenario.n_uavs, params.scenario.n_slots
    rate = float(getattr(args, 'rate', 20.0) or 20.0)
    flood_s = float(getattr(args, 'flood_seconds', 20.0) or 20.0)
    policy = getattr(args, 'policy', None) or 'greedy'
    episodes = max(1, math.ceil(flood_s * rate / slots))  # per phase
    env = ros_env(os.getpid() % 100 + 1 if 'ROS_DOMAIN_ID' not in os.environ else None)
    with tempfile.TemporaryDirectory(prefix='uav-wet-bench-flood-') as tmp:
        tmp = Path(tmp)
        stats = tmp / 'stats' / 'world.json'
        cfg = Config(params_file=params_file, policy=policy, mode='realtime',
                     seed=int(getattr(args, 'seed', 0) or 0), stats_dir=str(tmp / 'stats'),
                     extra_world=[f'rate:={rate}'])
        system = System(commands(cfg), env, tmp / 'logs')
        phases: dict[str, dict] = {}
        try:
            s, t = _episode_end(stats, 0, 120, system)  # the start-up episode is not timed
            for phase, topic, qos in (('clean', None, None),
                                      ('observation_flood', '/uav0/observation', 'latched'),
                                      ('command_flood', '/uav0/command', 'latched')):
                flooder = _flooder(topic, qos, 0, env) if topic else None
                start, t0, e0 = s, t, s['episodes_done']
                s, t = _episode_end(stats, e0 + episodes - 1, 60 + 4 * flood_s, system)
                sent = _stop_flooder(flooder) if flooder else {}
                done = s['episodes_done'] - e0
                miss = [b - a for a, b in zip(start['faults']['missing'],
                                              s['faults']['missing'])]
                foreign = [b - a for a, b in zip(start['faults']['foreign'],
                                                 s['faults']['foreign'])]
                phases[phase] = {
                    'episodes': done, 'seconds': round(t - t0, 2),
                    'slots_per_s': round(done * slots / (t - t0), 2),
                    'missing_pct': [round(100.0 * m / (done * slots), 2) for m in miss],
                    'world_foreign_commands': foreign,
                    'flood_messages_per_s': (round(sent['sent'] / sent['seconds'], 1)
                                             if sent.get('seconds') else None),
                    'flood_topic': topic}
                s, t = _episode_end(stats, s['episodes_done'], 60, system)  # a flood's tail
            pids = {'world': system.procs['world'].pid, 'uav0': system.procs['uav0'].pid}
            before = {k: rss_mb(p) for k, p in pids.items()}
            for topic, qos in (('/uav0/command', 'latched'), ('/uav0/observation', 'latched')):
                big = _flooder(topic, qos, BIG_BYTES, env)
                time.sleep(8.0)
                _stop_flooder(big)
            time.sleep(3.0)
            after = {k: rss_mb(p) for k, p in pids.items()}
            _episode_end(stats, s['episodes_done'], 60, system)  # still running
        finally:
            system.stop()
    clean, obs, cmd = (phases[k] for k in ('clean', 'observation_flood', 'command_flood'))
    growth = {k: round(100.0 * (after[k] / before[k] - 1.0), 1) for k in pids
              if before[k] and after[k]}
    figures = {
        'observation_flood_missing_pct': obs['missing_pct'][0],
        'command_flood_slot_rate_ratio': round(cmd['slots_per_s'] / clean['slots_per_s'], 3),
        'command_flood_missing_pct': max(cmd['missing_pct']),
        'rss_growth_pct': max(growth.values()) if growth else None}
    met = {k: (v is not None and (v >= TARGETS[k] if k.endswith('ratio') else v <= TARGETS[k]))
           for k, v in figures.items()}
    return {'benchmark': 'flood', 'params': params_file, 'mode': 'realtime', 'rate': rate,
            'policy': policy, 'uavs': n, 'slots_per_episode': slots,
            'episodes_per_phase': episodes, 'phases': phases,
            'oversized': {'bytes': BIG_BYTES, 'rss_mb_before': before, 'rss_mb_after': after,
                          'rss_growth_pct': growth},
            **figures, 'targets': TARGETS, 'met': met, 'machine_cpus': os.cpu_count()}


def flood(topic: str, qos: str, size: int) -> dict:
    """Publish forged tagged arrays on ``topic`` as fast as possible until SIGINT: slot-sized
    ones (``size`` 0) or one of ``size`` bytes every 0.5 s."""
    import numpy as np
    import rclpy

    from uav_wet_ros.wire import arrays
    from uav_wet_ros.wire import topics as itf

    stop = []
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('flooder')
    profile = itf.qos_latched(itf.READER_DEPTH) if qos == 'latched' else itf.qos_stream(16)
    from std_msgs.msg import Float64MultiArray
    pub = node.create_publisher(Float64MultiArray, topic, profile)
    payload = np.zeros(max(3, size // 8 - 3)) if size else np.asarray([1.0, 0.5, 1.0])
    msg = arrays.tagged_array((1, 0, 0), payload, ('data',))
    deadline = time.monotonic() + 30
    while not stop and time.monotonic() < deadline and not pub.get_subscription_count():
        time.sleep(0.05)
    sent, start = 0, time.monotonic()
    while not stop:
        pub.publish(msg)
        sent += 1
        if size:
            time.sleep(0.5)
    seconds = time.monotonic() - start
    node.destroy_node()
    rclpy.shutdown()
    return {'sent': sent, 'seconds': round(seconds, 3)}


if __name__ == '__main__':
    print(json.dumps(flood(sys.argv[1], sys.argv[2], int(sys.argv[3]))), flush=True)
