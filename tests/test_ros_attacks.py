"""Attacks from a process on the same DDS domain, against real nodes on loopback: forged actor
broadcasts to an agent, forged and non-finite episodes on ``/global/*`` to the controller,
forged commands and observations during a lockstep episode,
true-looking records and weights from a second publisher. Each attack must leave the node
running and take nothing forged in."""
from __future__ import annotations

import json
from pathlib import Path
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from support import broadcast, forged, make_actor, Puppet, spin_until, TEST  # noqa: E402

from uav_wet.params import load_params  # noqa: E402
from uav_wet.records.experience import read_experience  # noqa: E402
from uav_wet.sim import VecEnv  # noqa: E402
from uav_wet_ros.wire import arrays  # noqa: E402
from uav_wet_ros.wire.subscriptions import AVAILABLE, NOT_AVAILABLE  # noqa: E402

pytestmark = pytest.mark.ros
by_origin = pytest.mark.skipif(not AVAILABLE, reason=NOT_AVAILABLE)


def _spin_for(ex, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.02)


@pytest.mark.parametrize('executor', ['python', 'events'])
def test_rcl_take_gives_each_sample_with_its_publisher_gid(probe, monkeypatch,
                                                           executor):
    """Where rclpy's own info has no publisher gid (rclpy 7, Jazzy; forced here on any
    rclpy): InfoSubscription takes each sample through rcl's C API, under the Python and
    the events executor, with its bytes as DDS carried them, its writer's GUID as the graph
    shows it and its sequence number; a sample of 3 MiB leaves no buffer of that size behind."""
    import rclpy
    from rclpy.serialization import serialize_message
    from std_msgs.msg import UInt8MultiArray

    from uav_wet_ros.wire import subscriptions as subs
    from uav_wet_ros.wire.topics import qos_latched
    from uav_wet_ros.wire.trust import publisher_gid

    monkeypatch.setattr(subs, 'NATIVE', False)
    monkeypatch.setattr(subs, '_RCL_TAKE', subs._RclTake())
    probe_node, probe_ex = probe
    node, ex = probe_node, probe_ex
    if executor == 'events':
        from rclpy.experimental import EventsExecutor
        node = rclpy.create_node('rcl_take_events', context=probe_node.context)
        ex = EventsExecutor(context=probe_node.context)
        ex.add_node(node)
    try:
        got: list[tuple[bytes, dict]] = []
        subs.InfoSubscription(node, UInt8MultiArray, '/rcl_take',
                                lambda m, i: got.append((m, i)), qos_latched(8), raw=True)
        pub = probe_node.create_publisher(UInt8MultiArray, '/rcl_take', qos_latched(8))
        msgs = [UInt8MultiArray(data=bytes([k]) * n) for k, n in ((1, 10), (2, 3 << 20), (3, 5))]
        for m in msgs:
            pub.publish(m)
        spin_until(ex, lambda: len(got) == 3, 20, 'three samples')
        gid = bytes(probe_node.get_publishers_info_by_topic('/rcl_take')[0].endpoint_gid)
        assert [m for m, _ in got] == [serialize_message(m) for m in msgs]
        assert [publisher_gid(i) for _, i in got] == [gid] * 3
        assert [i['publication_sequence_number'] for _, i in got] == [1, 2, 3]
        assert subs._RCL_TAKE._bytes.buffer_capacity <= subs.SHRINK_ABOVE
    finally:
        if node is not probe_node:
            ex.shutdown()
            node.destroy_node()


def test_forged_actor_broadcasts_neither_stop_nor_steer_an_agent(procs, probe, tmp_path):
    """A bad config, a malformed scenario, NaN weights, bytes that are no safetensors, and a far
    version of the run in use: each refused and counted; the agent keeps running and takes the
    controller's next real versions."""
    import copy

    from safetensors.numpy import load
    from std_msgs.msg import Int64, UInt8MultiArray

    from uav_wet.act.weights import decode_weights
    from uav_wet_ros.wire import topics as itf

    node, ex = probe
    params = load_params(TEST)
    stats = tmp_path / 'agent.json'
    agent = procs.start('uav_agent', '-r', '__ns:=/uav0', '--params-file', TEST,
                        '-p', 'policy:=controller', '-p', 'mode:=train',
                        '-p', f'stats_path:={stats}', log='uav0')
    versions: list[int] = []
    node.create_subscription(Int64, f'/uav0/{itf.POLICY_VERSION}',
                             lambda m: versions.append(m.data), itf.qos_latched())
    pub = node.create_publisher(UInt8MultiArray, itf.TRAINING_ACTOR, itf.qos_latched())
    spin_until(ex, lambda: pub.get_subscription_count() > 0 and 'ready' in procs.log(agent),
               60, 'the agent')
    config = decode_weights(broadcast(params, 1)).config
    two = copy.deepcopy(config)
    two['scenario']['n_uavs'] = 'two'
    nan = dict(load(broadcast(params, 1)))
    next(iter(nan.values())).flat[0] = np.nan

    def send(data: bytes, wait: float = 0.6) -> None:
        pub.publish(UInt8MultiArray(data=data))
        _spin_for(ex, wait)

    bad = [forged(params, 2, config={}), forged(params, 2, config=two),
           forged(params, 2, arrays=nan), b'\x07' * 64]
    send(broadcast(params, 1), 0.0)  # the controller's first version (and a warm agent)
    spin_until(ex, lambda: versions and versions[-1] == 1, 30, 'version 1 taken')
    for data in bad:
        send(data)
    send(broadcast(params, 10**15))  # the run in use, far ahead: refused
    send(broadcast(params, 2, seed=1), 0.0)
    spin_until(ex, lambda: versions[-1] == 2, 30, 'version 2 taken after the forgeries')
    assert agent.poll() is None, procs.log(agent)
    assert procs.stop(agent) == 0  # its stats are written at exit
    assert json.loads(stats.read_text())['weights_refused'] == len(bad) + 1
    log = procs.log(agent)
    assert 'Traceback' not in log and 'bad scenario' in log


def test_forged_and_non_finite_episodes_never_reach_the_file(procs, probe, tmp_path):
    """A process publishing whole episodes on /global/* and iot/positions: one with a reward of
    1e6 in every slot, one with a NaN observation and a changed reward (its other slots are true
    transitions), one true: the controller records no slot that is not what the model does
    (each counted as invalid), and every true one."""
    from std_msgs.msg import Float64MultiArray

    from uav_wet_ros.wire import arrays
    from uav_wet_ros.wire import topics as itf

    node, ex = probe
    params = load_params(TEST)
    s = params.scenario
    xp, stats = tmp_path / 'x.uwx', tmp_path / 'controller.json'
    controller = procs.start('central_controller', '--params-file', TEST,
                             '-p', f'experience_path:={xp}', '-p', f'stats_path:={stats}')
    qos = itf.qos_latched(256)
    pubs = {name: node.create_publisher(Float64MultiArray, name, qos)
            for name in (itf.GLOBAL_OBSERVATION, itf.GLOBAL_ACTION, itf.GLOBAL_REWARD)}
    dev_pub = node.create_publisher(Float64MultiArray, itf.DEVICE_POSITIONS, itf.qos_latched(4))
    spin_until(ex, lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 60,
               'the controller')

    def episode(run: int, seed: int, spoil) -> None:
        """One episode of hovering UAVs (radiating), true to the model, then ``spoil``t."""
        env = VecEnv(params, 1, seed=seed, dtype=np.float64, auto_reset=False)
        obs = env.reset()[0]
        dev_pub.publish(arrays.tagged_array((run, 0, 0), env.device_xy[0], ('device', 'xy')))
        action = np.tile([0.0, 0.0, 1.0], (s.n_uavs, 1))
        for t in range(s.n_slots):
            nxt, rew = env.step(action[None])[:2]
            o, r = spoil(t, obs.copy(), rew[0].copy())
            pubs[itf.GLOBAL_OBSERVATION].publish(arrays.tagged_array((run, 0, t), o, ('uav', 's')))
            pubs[itf.GLOBAL_ACTION].publish(arrays.tagged_array(
                (run, 0, t), np.column_stack([action, np.zeros(s.n_uavs)]), ('uav', 'a')))
            pubs[itf.GLOBAL_REWARD].publish(arrays.tagged_array((run, 0, t), r, ('uav',)))
            obs = nxt[0]
            ex.spin_once(timeout_sec=0.0)
        pubs[itf.GLOBAL_OBSERVATION].publish(arrays.tagged_array((run, 0, s.n_slots), obs,
                                                              ('uav', 's')))
        _spin_for(ex, 1.0)

    def big_reward(t, o, r):
        r[0] = 1e6
        return o, r

    def nan_obs(t, o, r):
        if t == 5:
            o[1, 0] = np.nan
        return o, r + (1e-3 if t == 7 else 0.0)

    episode(11, 1, big_reward)
    episode(12, 2, nan_obs)
    episode(13, 3, lambda t, o, r: (o, r))  # a true episode: recorded
    true = 2 * s.n_slots - 3  # all but slots 4 and 5 (o' or o NaN) and 7 (reward) of run 12
    spin_until(ex, lambda: stats.exists() and json.loads(stats.read_text())['records'] >= true,
               30, 'the true slots recorded')
    assert controller.poll() is None, procs.log(controller)
    st = json.loads(stats.read_text())
    assert st['records'] == true and st['invalid'][''] == s.n_slots + 3, st
    procs.stop(controller)
    _, rec = read_experience(xp)
    assert sorted(set(rec['run'].astype(int))) == [12, 13] and len(rec['run']) == true
    assert sorted(set(rec['slot'][rec['run'] == 12].astype(int))) == sorted(
        set(range(s.n_slots)) - {4, 5, 7})
    assert np.isfinite(rec['obs']).all() and np.abs(rec['reward']).max() < 100
    assert 'Traceback' not in procs.log(controller)


class Forger:
    """A process of its own on the domain (own context, node and thread): answers each
    observation of UAV 1 at once with a command for the slot and the next one (full speed),
    and sends UAV 0 an observation of the next slot, one of an episode 10^6 ahead and its
    device map. It starts at slot 2, once the nodes have heard from the real publishers."""

    def __init__(self, domain_id: int, params):
        import threading

        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import Float64MultiArray

        from uav_wet_ros.wire import topics as itf
        self.params, self.sent, self.itf, self.stop = params, [], itf, threading.Event()
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node('forger', context=self.ctx)
        qos = itf.qos_latched(10)
        self.cmd1 = self.node.create_publisher(Float64MultiArray, '/uav1/command', qos)
        self.obs0 = self.node.create_publisher(Float64MultiArray, '/uav0/observation', qos)
        self.dev0 = self.node.create_publisher(Float64MultiArray, '/uav0/device_positions', qos)
        self.node.create_subscription(Float64MultiArray, '/uav1/observation', self._on, qos)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self.stop.is_set():
            self.ex.spin_once(timeout_sec=0.02)

    def _on(self, msg) -> None:
        s = self.params.scenario
        (run, ep, t), obs = arrays.untag(msg, self.params.obs_dim)
        if t < 2:
            return
        for slot in (t, t + 1):
            self.cmd1.publish(arrays.tagged_array(
                (run, ep, slot), np.array([s.max_speed, 0.5, 1.0]), ('action',)))
        self.obs0.publish(arrays.tagged_array((run, ep, t + 1), obs + 100.0, ('state',)))
        self.dev0.publish(arrays.tagged_array((run, ep + 10**6, 0), np.zeros(2 * s.n_devices),
                                              ('device', 'xy')))
        self.obs0.publish(arrays.tagged_array((run, ep + 10**6, 0), obs, ('state',)))
        self.sent.append(t)

    def close(self) -> None:
        import rclpy
        self.stop.set()
        self.thread.join(5)
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


@by_origin
def test_forged_commands_and_observations_steer_nothing(domain, procs, probe,
                                                        tmp_path):
    """UAV 1 is played by a pinned publisher that answers 20 ms after each observation
    (hovering); a forger answers at once and feeds UAV 0's agent (an actor: its command depends
    on its observation) forged observations ahead of the world's. The episode, applied actions
    included, is the one without the forger bit for bit, and every forgery is counted."""

    node, ex = probe
    params = load_params(TEST)
    actor = make_actor(params, tmp_path / 'actor')

    attacker: list[Forger] = []  # the forger of the run in progress, if any

    def slow_hover(tag, obs):
        if attacker and tag[2] == 0:  # UAV 1 holds slot 0 until the forger reads the world's
            # observations and UAV 0's agent reads the forger's (discovery took seconds)
            f = attacker[0].node
            end = time.monotonic() + 30
            while not (f.count_publishers('/uav1/observation') and
                       f.count_subscribers('/uav0/observation')):
                assert time.monotonic() < end, 'the forger found neither world nor agent'
                time.sleep(0.05)
        time.sleep(0.02)  # the forger's commands come first
        return [itf_tagged(tag, [0.0, 0.0, 1.0])]
    Puppet(node, 1, slow_hover)

    def run(name: str, forger: Forger | None) -> dict:
        out = tmp_path / name
        attacker[:] = [forger] if forger is not None else []
        world = procs.start('world_sim', '--params-file', TEST, '-p', 'seed:=4',
                            '-p', 'exit_after_episode:=true', '-p', 'markers:=false',
                            '-p', f'record_path:={out}.npz', '-p', f'stats_path:={out}.json',
                            log=f'world-{name}')
        agent = procs.start('uav_agent', '-r', '__ns:=/uav0', '--params-file', TEST,
                            '-p', f'policy:={actor}', '-p', f'stats_path:={out}-uav0.json',
                            log=f'uav0-{name}')
        spin_until(ex, lambda: world.poll() is not None, 90, f'the episode ({name})')
        assert world.returncode == 0 and procs.stop(agent) == 0, procs.log(world)
        with np.load(f'{out}.npz') as f, np.load(f'{out}.inputs.npz') as g:
            got = {k: f[k] for k in f.files} | {'action': g['action'], 'missing': g['missing']}
        got['world'] = json.loads(Path(f'{out}.json').read_text())
        got['uav0'] = json.loads(Path(f'{out}-uav0.json').read_text())
        return got

    clean = run('clean', None)
    forger = Forger(domain, params)
    try:
        attacked = run('attacked', forger)
    finally:
        forger.close()
    n = params.scenario.n_slots
    assert len(forger.sent) > n // 2, len(forger.sent)
    assert clean['missing'].sum() == attacked['missing'].sum() == 0
    for key in ('action', 'uav_xy', 'uav_battery', 'device_battery', 'wet', 'reward'):
        np.testing.assert_array_equal(attacked[key], clean[key], err_msg=key)
    np.testing.assert_array_equal(attacked['action'][:, 1], np.tile([0.0, 0.0, 1.0], (n, 1)))
    assert (attacked['action'][:, 0] != attacked['action'][0, 0]).any()  # UAV 0 did decide
    foreign = attacked['world']['faults']['foreign']
    assert foreign[0] == 0 and foreign[1] >= len(forger.sent), foreign
    seen = attacked['uav0']['foreign']
    from uav_wet_ros.wire.subscriptions import NATIVE
    # rclpy 7 (Jazzy, rcl's take under its events executor): the agent's 16-deep keep-last
    # history drops some of the forger's samples (2 per slot) before they are taken and counted
    # (34-64 of 196 counted, measured); the world's own all came through (nothing missing above)
    assert seen.get('/uav0/observation', 0) >= (len(forger.sent) if NATIVE else 1), seen
    assert seen.get('/uav0/device_positions', 0) >= 1, seen
    assert clean['world']['faults']['foreign'] == [0, 0] and clean['uav0']['foreign'] == {}


def itf_tagged(tag, action):
    return arrays.tagged_array(tag, np.asarray(action, dtype=float), ('action',))


@by_origin
def test_true_looking_records_and_weights_from_a_second_publisher(procs, probe,
                                                                  tmp_path):
    """A second publisher beside the one a node took a topic from first: its episode, true to
    the model but of another run, never reaches the experience file; its actor broadcast, valid
    and of a new run, is not taken; the first publisher's next ones are."""
    from std_msgs.msg import Float64MultiArray, Int64, UInt8MultiArray

    from uav_wet_ros.wire import arrays
    from uav_wet_ros.wire import topics as itf

    node, ex = probe
    params = load_params(TEST)
    s = params.scenario
    xp, stats = tmp_path / 'x.uwx', tmp_path / 'controller.json'
    agent_stats = tmp_path / 'agent.json'
    controller = procs.start('central_controller', '--params-file', TEST,
                             '-p', f'experience_path:={xp}', '-p', f'stats_path:={stats}')
    agent = procs.start('uav_agent', '-r', '__ns:=/uav0', '--params-file', TEST,
                        '-p', 'policy:=controller', '-p', 'mode:=train',
                        '-p', f'stats_path:={agent_stats}', log='uav0')
    qos = itf.qos_latched(256)
    names = (itf.GLOBAL_OBSERVATION, itf.GLOBAL_ACTION, itf.GLOBAL_REWARD, itf.DEVICE_POSITIONS)
    real = {n: node.create_publisher(Float64MultiArray, n, qos) for n in names}
    weights = node.create_publisher(UInt8MultiArray, itf.TRAINING_ACTOR, itf.qos_latched())
    versions: list[int] = []
    node.create_subscription(Int64, f'/uav0/{itf.POLICY_VERSION}',
                             lambda m: versions.append(m.data), itf.qos_latched())
    spin_until(ex, lambda: all(p.get_subscription_count() > 0 for p in real.values())
               and weights.get_subscription_count() > 0 and 'ready' in procs.log(agent),
               60, 'the controller and the agent')

    def episode(pubs, run: int, seed: int) -> None:
        env = VecEnv(params, 1, seed=seed, dtype=np.float64, auto_reset=False)
        obs = env.reset()[0]
        pubs[itf.DEVICE_POSITIONS].publish(arrays.tagged_array((run, 0, 0), env.device_xy[0],
                                                            ('device', 'xy')))
        action = np.tile([0.0, 0.0, 1.0], (s.n_uavs, 1))
        for t in range(s.n_slots):
            nxt, rew = env.step(action[None])[:2]
            for name, value in ((itf.GLOBAL_OBSERVATION, obs), (itf.GLOBAL_ACTION, np.column_stack(
                    [action, np.zeros(s.n_uavs)])), (itf.GLOBAL_REWARD, rew[0])):
                pubs[name].publish(arrays.tagged_array((run, 0, t), value, ('x',)))
            obs = nxt[0]
            ex.spin_once(timeout_sec=0.0)
        pubs[itf.GLOBAL_OBSERVATION].publish(arrays.tagged_array((run, 0, s.n_slots), obs, ('x',)))
        _spin_for(ex, 1.0)

    episode(real, 21, 1)  # the first publisher heard from: taken
    weights.publish(UInt8MultiArray(data=broadcast(params, 1)))
    spin_until(ex, lambda: versions and versions[-1] == 1, 30, 'version 1 taken')
    spin_until(ex, lambda: stats.exists() and json.loads(stats.read_text())['records']
               >= s.n_slots, 30, 'the first episode recorded')

    # From the first publisher, but larger than a reward record can be: refused undecoded.
    real[itf.GLOBAL_REWARD].publish(arrays.tagged_array((21, 1, 0), np.zeros(100_000), ('x',)))
    forger = {n: node.create_publisher(Float64MultiArray, n, qos) for n in names}
    forged_weights = node.create_publisher(UInt8MultiArray, itf.TRAINING_ACTOR,
                                           itf.qos_latched())
    spin_until(ex, lambda: forged_weights.get_subscription_count() > 0
               and all(p.get_subscription_count() > 0 for p in forger.values()), 30, 'matching')
    episode(forger, 22, 2)
    forged_weights.publish(UInt8MultiArray(data=broadcast(params, 5, run=99)))
    _spin_for(ex, 1.0)
    episode(real, 23, 3)
    weights.publish(UInt8MultiArray(data=broadcast(params, 2, seed=1)))
    spin_until(ex, lambda: versions[-1] == 2, 30, 'version 2 taken')
    spin_until(ex, lambda: json.loads(stats.read_text())['records'] >= 2 * s.n_slots, 30,
               'the second true episode recorded')
    assert controller.poll() is None and agent.poll() is None
    assert 5 not in versions
    st = json.loads(stats.read_text())
    assert st['records'] == 2 * s.n_slots and st['foreign'][''] >= 3 * s.n_slots + 2, st
    assert st['oversized'] == {'': 1}, st
    procs.stop(controller)
    assert procs.stop(agent) == 0
    _, rec = read_experience(xp)
    assert sorted(set(rec['run'].astype(int))) == [21, 23]
    assert json.loads(agent_stats.read_text())['foreign'] == {itf.TRAINING_ACTOR: 1}


def _bound_addresses(pids) -> list[tuple[str, str, int, int]]:
    """(protocol, local address, port, pid) of every socket of ``pids``, from /proc (what
    ``ss -tulpn`` lists)."""
    import ipaddress
    import os
    inodes = {}
    for pid in pids:
        try:
            fds = list(Path(f'/proc/{pid}/fd').iterdir())
        except OSError:
            continue
        for fd in fds:
            try:
                link = os.readlink(fd)
            except OSError:
                continue
            if link.startswith('socket:['):
                inodes[link[8:-1]] = pid
    out = []
    for proto in ('udp', 'udp6', 'tcp', 'tcp6'):
        for line in Path(f'/proc/net/{proto}').read_text().splitlines()[1:]:
            f = line.split()
            if f[9] in inodes:
                addr, port = f[1].split(':')
                raw = bytes.fromhex(addr)  # 32-bit words in host (little-endian) order
                raw = b''.join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
                out.append((proto, str(ipaddress.ip_address(raw)), int(port, 16), inodes[f[9]]))
    return out


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        for task in Path(f'/proc/{p}/task').glob('*/children'):
            todo += [int(c) for c in task.read_text().split()]
    return out


def test_up_binds_loopback_only_and_is_found_from_localhost(domain, probe, tmp_path):
    """``uav-wet up`` with the default discovery (this host): every socket of every process of
    the system is bound to 127.0.0.1 (rmw_fastrtps's own LOCALHOST mode leaves UDP sockets on
    0.0.0.0 and the machine's address), and a node in LOCALHOST mode (this test's
    rclpy) still finds it and reads its topics."""
    import ipaddress
    import signal
    import subprocess
    import sys

    from std_msgs.msg import Float64MultiArray

    from uav_wet_ros.system.supervisor import ros_env
    from uav_wet_ros.wire import topics as itf

    node, ex = probe
    hoe = []
    node.create_subscription(Float64MultiArray, '/' + itf.HOE, hoe.append, itf.qos_stream())
    up = subprocess.Popen([sys.executable, '-m', 'uav_wet.cli', 'up', '--params-file', TEST,
                           '--policy', 'hover', '--experience', str(tmp_path / 'x.uwx'),
                           '--log-dir', str(tmp_path)], env=ros_env(domain),
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                          start_new_session=True)
    try:
        spin_until(ex, lambda: len(hoe) > 50, 60, 'iot/hoe from the system')
        pids = _descendants(up.pid)
        assert len(pids) >= 5, pids  # up, world, 2 agents, controller
        rows = _bound_addresses(pids)
        assert len(rows) >= 4 * 3, rows  # a few DDS sockets in each node
        outside = [r for r in rows if not ipaddress.ip_address(r[1]).is_loopback]
        assert outside == [], outside
    finally:
        up.send_signal(signal.SIGINT)
        _, err = up.communicate(timeout=30)
    assert up.returncode == 0, err.decode()


def test_a_bench_stopped_by_sigterm_stops_the_nodes_it_started(domain, tmp_path):
    """``uav-wet bench soak`` (like every bench that starts a system) ended with SIGTERM stops
    its nodes: they were left running, orphaned, on the DDS domain."""
    import signal
    import subprocess
    import sys

    from uav_wet_ros.system.supervisor import ros_env

    bench = subprocess.Popen([sys.executable, '-m', 'uav_wet.cli', 'bench', 'soak', '--minutes',
                              '2', '--params', TEST], env=ros_env(domain),
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             start_new_session=True)
    try:
        end = time.monotonic() + 60
        while len(pids := _descendants(bench.pid)) < 5 and time.monotonic() < end:
            time.sleep(0.5)  # the bench, the world, 2 agents, the controller
        assert len(pids) >= 5, pids
        time.sleep(3.0)  # running
        bench.send_signal(signal.SIGTERM)
        _, err = bench.communicate(timeout=60)
    finally:
        if bench.poll() is None:
            bench.kill()
    assert bench.returncode == 130, err.decode()
    end = time.monotonic() + 15
    while (alive := [p for p in pids[1:] if Path(f'/proc/{p}').exists()
                     and Path(f'/proc/{p}/stat').read_text().split()[2] != 'Z']) \
            and time.monotonic() < end:
        time.sleep(0.2)
    assert alive == [], f'nodes left running: {alive}'


@pytest.mark.slow
def test_sros2_policy_allows_what_each_node_does(domain, probe, tmp_path):
    """The SROS2 policy of the graph (``uav-wet up --sros2-policy``) against the running graph,
    started with one enclave per node (``--enclave-root``; security is off here: the PyPI Fast
    DDS has no security plugins): every topic each node publishes or subscribes, and every
    service it serves, is allowed in its enclave's profile; an agent may publish no other UAV's
    command and only the world the observations."""
    import xml.etree.ElementTree as ET

    from std_msgs.msg import Float64MultiArray

    from uav_wet_ros.system.sros2 import policy_xml
    from uav_wet_ros.system.supervisor import command, ros_env, System
    from uav_wet_ros.system.up import Config, nodes
    from uav_wet_ros.wire import topics as itf

    node, ex = probe
    cfg = Config(params_file=TEST, policy='random', experience=str(tmp_path / 'x.uwx'),
                 bag=str(tmp_path / 'bag'))
    specs = nodes(cfg)
    policy = ET.fromstring(policy_xml(specs, load_params(TEST).scenario.n_uavs, '/uav_wet'))
    allowed = {}
    for enc in policy.iter('enclave'):
        for prof in enc.iter('profile'):
            ns, name = prof.get('ns'), prof.get('node')
            full = f'{ns.rstrip("/")}/{name}'
            allowed[(ns, name)] = {
                'enclave': enc.get('path'),
                'publish': {t.text for t in prof.findall('topics[@publish="ALLOW"]/topic')},
                'subscribe': {t.text for t in prof.findall('topics[@subscribe="ALLOW"]/topic')},
                'reply': {s.text.replace('~', full) for s in prof.findall('services/service')}}
    assert allowed[('/uav1', 'uav_agent')]['publish'] & {'/uav0/command', '/uav1/observation'} \
        == set()
    assert allowed[('/uav1', 'uav_agent')]['enclave'] == '/uav_wet/uav1'
    hoe = []
    node.create_subscription(Float64MultiArray, '/' + itf.HOE, hoe.append, itf.qos_stream())
    cmds = {s.key: command(s, cfg.install, '/uav_wet') for s in specs}
    assert cmds['world'][cmds['world'].index('--enclave') + 1] == '/uav_wet/world'
    system = System(cmds, ros_env(domain), tmp_path / 'logs')
    try:
        spin_until(ex, lambda: len(hoe) > 20, 60, 'the system running')
        spin_until(ex, lambda: set(allowed) <= set(
            (ns, name) for name, ns in node.get_node_names_and_namespaces()), 30, 'every node')
        _spin_for(ex, 1.0)  # their endpoints too
        seen = {}
        for name, ns in node.get_node_names_and_namespaces():
            if name == node.get_name():
                continue
            seen[(ns, name)] = (
                {t for t, _ in node.get_publisher_names_and_types_by_node(name, ns)},
                {t for t, _ in node.get_subscriber_names_and_types_by_node(name, ns)},
                {t for t, _ in node.get_service_names_and_types_by_node(name, ns)})
    finally:
        system.stop()
    assert set(seen) == set(allowed), (set(seen), set(allowed))
    for key, (pub, sub, srv) in seen.items():
        assert pub <= allowed[key]['publish'], (key, pub - allowed[key]['publish'])
        assert sub <= allowed[key]['subscribe'], (key, sub - allowed[key]['subscribe'])
        assert srv <= allowed[key]['reply'], (key, srv - allowed[key]['reply'])
    assert '/uav0/command' in seen[('/', 'recorder_reader')][1]  # the recorder reads it all
