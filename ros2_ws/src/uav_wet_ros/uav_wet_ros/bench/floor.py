"""``uav-wet bench floor``: the floor of a lockstep slot over rclpy, i.e. the messages of one
``uav-wet bench ros`` slot and nothing else of this project, in the same 6 Python processes, on
rclpy's events executor, raw (serialized) subscriptions and bytes publishes, the nodes' QoS and
Fast DDS profile (:func:`uav_wet_ros.wire.dds.dds_environment`).

Per slot a stand-in world publishes 4 team states (latched, no reader), 4 observations
(latched, one agent each), ``global/observation`` (latched, 16384 deep, the controller), HoE,
device battery and ``/clock`` (volatile, no reader); each stand-in agent takes its observation
and publishes a command (latched); once the world has the 4 commands it publishes
``global/action`` and ``global/reward`` (the controller) and starts the next slot. Variants:

* ``messages``: that alone;
* ``messages_and_compute``: plus a busy loop of the CPU time this machine needs for the
  scenario's model step in the world and for one actor decision in each agent (both measured
  in-process first, ``stand_ins``): what a slot costs with no overhead of this project at all;
* ``recording_tap``: plus the 9 display messages (4 poses, 4 batteries, markers), which a
  recorder makes the world publish, and a 7th process that reads every topic as the
  ``recorder`` node does (raw takes polled every 20 ms, no executor dispatch) and writes
  nothing: the DDS side of recording every topic, without the bag.

``bounds`` turns these into what no implementation over rclpy in Python can beat on this
machine: the CPU per slot with compute, the speed-up 2 simulators can give on its cores (each
system's CPU per slot times its slots/s is the cores it keeps busy), and the tap's share of
slots/s.
"""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

from uav_wet_ros.wire import topics as itf

N_UAVS = 4
SIZES = {'observation': 300, 'global': 1100, 'device': 120, 'command': 100, 'small': 40,
         'markers': 2000}  # serialized bytes, about those of the training scenario
WARMUP_SLOTS = 500


def _qos(latched: bool, depth: int):
    """The project's QoS: latched (reliable, transient-local) or stream (reliable, volatile)."""
    return (itf.qos_latched if latched else itf.qos_stream)(depth)


def _payload(kind: str) -> bytes:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray
    return serialize_message(Float64MultiArray(data=[0.5] * (SIZES[kind] // 8)))


def _busy(seconds: float) -> None:
    if seconds > 0:
        end = time.thread_time() + seconds
        while time.thread_time() < end:
            pass


def _node(name: str):
    from uav_wet_ros.wire.dds import dds_environment
    os.environ.update(dds_environment(dict(os.environ)))
    import rclpy
    rclpy.init()
    return rclpy.create_node(name)


def _spin(node, done=None) -> None:
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future
    done = done or Future()
    ex = EventsExecutor()
    ex.add_node(node)
    try:
        while not done.done():
            ex.spin_until_future_complete(done, timeout_sec=0.1)
    except (ExternalShutdownException, KeyboardInterrupt):  # the parent's terminate()
        pass


def _agent(k: int, work_s: float) -> None:
    from std_msgs.msg import Float64MultiArray
    node = _node(f'floor_uav{k}')
    cmd = node.create_publisher(Float64MultiArray, f'/floor/uav{k}/command', _qos(True, 1))
    body = _payload('command')

    def on_obs(data) -> None:
        _busy(work_s)
        cmd.publish(body)

    node.create_subscription(Float64MultiArray, f'/floor/uav{k}/observation', on_obs,
                             _qos(True, 1), raw=True)
    _spin(node)


def _controller() -> None:
    from std_msgs.msg import Float64MultiArray
    node = _node('floor_controller')
    for name in ('observation', 'action', 'reward'):
        node.create_subscription(Float64MultiArray, f'/floor/global/{name}', lambda _: None,
                                 _qos(True, itf.BACKLOG_SLOTS), raw=True)
    _spin(node)


def _topics() -> list[tuple[str, bool, int]]:
    """(topic, latched, reader depth) of every topic of the floor."""
    out = [(f'/floor/uav{k}/{n}', n in ('team_state', 'observation', 'command'), 1000)
           for k in range(N_UAVS) for n in ('team_state', 'observation', 'command', 'pose',
                                            'battery')]
    out += [(f'/floor/global/{n}', True, itf.BACKLOG_SLOTS) for n in ('observation', 'action',
                                                                 'reward')]
    return out + [(f'/floor/{n}', False, 1000) for n in ('hoe', 'device_battery', 'markers',
                                                          'clock')]


def _tap() -> None:
    import rclpy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray
    node = _node('floor_tap')
    reader = rclpy.create_node('floor_tap_reader')  # never spun: polled, as recorder.py does
    subs = [reader.create_subscription(Clock if name.endswith('clock') else Float64MultiArray,
                                       name, lambda _: None, _qos(latched, depth), raw=True)
            for name, latched, depth in _topics()]

    def poll() -> None:
        for sub in subs:
            while sub.handle.take_message(sub.msg_type, True) is not None:
                pass

    node.create_timer(0.02, poll)
    _spin(node)


def _world(seconds: float, work_s: float, display: bool, pids: list[int]) -> None:
    import rclpy
    from rclpy.task import Future
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray
    node = _node('floor_world')
    from uav_wet_ros.bench.system import cpu_seconds  # after _node: rclpy under the DDS settings
    f64 = Float64MultiArray
    pub = {name: node.create_publisher(Clock if name.endswith('clock') else f64, name,
                                       _qos(latched, itf.OUTAGE_SLOTS if '/global/' in name else
                                            (1 if latched else 10)))
           for name, latched, _ in _topics() if not name.endswith('/command')}
    team = [pub[f'/floor/uav{k}/team_state'] for k in range(N_UAVS)]
    obs = [pub[f'/floor/uav{k}/observation'] for k in range(N_UAVS)]
    shown = [pub[f'/floor/uav{k}/{n}'] for k in range(N_UAVS) for n in ('pose', 'battery')]
    p = {kind: _payload(kind) for kind in SIZES}
    got: set[int] = set()
    state = {'slot': 0}
    marks: list[tuple[int, float, list[float]]] = []
    done = Future()

    def begin() -> None:
        for w in team + obs:
            w.publish(p['observation'])
        pub['/floor/global/observation'].publish(p['global'])
        pub['/floor/hoe'].publish(p['device'])
        pub['/floor/device_battery'].publish(p['device'])
        pub['/floor/clock'].publish(Clock())
        if display:
            for w in shown:
                w.publish(p['small'])
            pub['/floor/markers'].publish(p['markers'])

    def on_cmd(k: int, _data) -> None:
        got.add(k)
        if len(got) < N_UAVS:
            return
        got.clear()
        _busy(work_s)
        pub['/floor/global/action'].publish(p['global'])
        pub['/floor/global/reward'].publish(p['small'])
        state['slot'] += 1
        now = time.perf_counter()
        if state['slot'] == WARMUP_SLOTS or (marks and now - marks[0][1] >= seconds):
            marks.append((state['slot'], now, [cpu_seconds(q) for q in pids]))
            if len(marks) == 2:
                done.set_result(None)
                return
        begin()

    for k in range(N_UAVS):
        node.create_subscription(Float64MultiArray, f'/floor/uav{k}/command',
                                 lambda data, k=k: on_cmd(k, data), _qos(True, 1), raw=True)
    want = [(f'/floor/uav{k}/observation', 1) for k in range(N_UAVS)] + [
        ('/floor/global/observation', 1)] + ([('/floor/markers', 1)] if display else [])
    end = time.monotonic() + 60.0
    while time.monotonic() < end and (any(node.count_subscribers(t) < n for t, n in want) or any(
            node.count_publishers(f'/floor/uav{k}/command') < 1 for k in range(N_UAVS))):
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(1.0)  # the matches of the other side too
    begin()
    _spin(node, done)
    (s0, t0, c0), (s1, t1, c1) = marks
    print(json.dumps({'slots': s1 - s0, 'slots_per_s': (s1 - s0) / (t1 - t0),
                      'cpu_s': [b - a for a, b in zip(c0, c1)]}))


def run_variant(seconds: float, world_work_s: float = 0.0, agent_work_s: float = 0.0,
                tap: bool = False, domain: int | None = None) -> dict:
    """One floor system; its slots/s and CPU ms per slot by process and summed."""
    from uav_wet_ros.system.supervisor import ros_env
    env = ros_env(domain)
    me = [sys.executable, '-m', 'uav_wet_ros.bench.floor', '--role']
    kids = [subprocess.Popen(me + ['agent', str(k), str(agent_work_s)], env=env)
            for k in range(N_UAVS)]
    kids.append(subprocess.Popen(me + ['controller'], env=env))
    if tap:
        kids.append(subprocess.Popen(me + ['tap'], env=env))
    names = [f'uav{k}' for k in range(N_UAVS)] + ['controller'] + (['tap'] if tap else [])
    try:
        out = subprocess.run(me + ['world', str(seconds), str(world_work_s), str(int(tap)),
                                   ','.join(str(q.pid) for q in kids)], env=env, check=True,
                             capture_output=True, text=True, timeout=120 + seconds).stdout
    finally:
        for q in kids:
            q.terminate()
        for q in kids:
            q.wait(10)
    got = json.loads(out.strip().splitlines()[-1])
    by = {n: round(1e3 * c / got['slots'], 3) for n, c in zip(['world'] + names, got['cpu_s'])}
    return {'slots': got['slots'], 'slots_per_s': round(got['slots_per_s'], 1),
            'cpu_ms_per_slot': round(sum(by.values()), 3), 'cpu_ms_per_slot_by_process': by}


def stand_ins(params_file: str, seed: int, n: int = 2000) -> dict:
    """CPU ms of the model step (one environment, float64, as the world runs it) and of one
    actor decision (the untrained mlp of ``uav-wet bench ros``), in-process, warm."""
    import numpy as np

    from uav_wet.act.policy_files import load_numpy_actor
    from uav_wet.params import load_params
    from uav_wet.sim.model import initial_condition, InitialCondition, Model
    from uav_wet_ros.bench.system import _bench_actor
    params = load_params(params_file)
    model = Model(params, np.float64)
    ic = initial_condition(params, seed)
    state = model.initial_state(InitialCondition(*(a[None] for a in ic)))
    rng = np.random.default_rng(seed)
    action = np.stack([rng.uniform(0, params.scenario.max_speed, params.scenario.n_uavs),
                       rng.uniform(-np.pi, np.pi, params.scenario.n_uavs),
                       rng.uniform(-1, 1, params.scenario.n_uavs)], axis=1)[None]
    c = time.thread_time()
    for _ in range(n):
        model.step(state, action)
    step_s = (time.thread_time() - c) / n
    with tempfile.TemporaryDirectory() as tmp:
        actor = load_numpy_actor(_bench_actor(params, Path(tmp) / 'actor'))
    obs = model.observation(state)[0]
    c = time.thread_time()
    for i in range(n):
        actor.act_one(i % params.scenario.n_uavs, obs[i % params.scenario.n_uavs], ic.device_xy)
    return {'model_step_ms': round(1e3 * step_s, 4),
            'decision_ms': round(1e3 * (time.thread_time() - c) / n, 4)}


def bench_floor(args: argparse.Namespace) -> dict:
    from uav_wet.bench import machine
    from uav_wet.paths import REPO
    params_file = getattr(args, 'params', None) or str(REPO / 'params' / 'paper_train.yaml')
    seconds = float(getattr(args, 'seconds', 2.0))
    work = stand_ins(params_file, int(getattr(args, 'seed', 0) or 0))
    w, a = work['model_step_ms'] * 1e-3, work['decision_ms'] * 1e-3
    domain = os.getpid() % 100 + 1 if 'ROS_DOMAIN_ID' not in os.environ else None
    v = {'messages': run_variant(seconds, domain=domain),
         'messages_and_compute': run_variant(seconds, w, a, domain=domain),
         'recording_tap': run_variant(seconds, w, a, tap=True, domain=domain)}
    mc, tap = v['messages_and_compute'], v['recording_tap']
    cores = os.cpu_count() or 1
    busy = mc['cpu_ms_per_slot'] * mc['slots_per_s'] / 1e3  # cores one system keeps busy
    return {'machine': machine(), 'params': params_file, 'seconds': seconds,
            'stand_ins': work, 'variants': v,
            'bounds': {
                'cpu_ms_per_slot_at_least': mc['cpu_ms_per_slot'],
                'cpu_target_ms': 1.5,
                'cores_busy_one_system': round(busy, 3),
                'two_sims_speedup_at_most': round(min(2.0, cores / busy), 3),
                'recording_tap_cost': round(1.0 - tap['slots_per_s'] / mc['slots_per_s'], 3),
                'recording_tap_cpu_ms_per_slot': round(
                    tap['cpu_ms_per_slot'] - mc['cpu_ms_per_slot'], 3)}}


def main(argv: list[str] | None = None) -> int:
    a = sys.argv[1:] if argv is None else argv
    if a[:1] != ['--role']:
        print('uav-wet bench floor --json runs this module (its processes take --role)',
              file=sys.stderr)
        return 2
    role, rest = a[1], a[2:]
    if role == 'agent':
        _agent(int(rest[0]), float(rest[1]))
    elif role == 'controller':
        _controller()
    elif role == 'tap':
        _tap()
    elif role == 'world':
        _world(float(rest[0]), float(rest[1]), bool(int(rest[2])),
               [os.getpid()] + [int(q) for q in rest[3].split(',')])
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
