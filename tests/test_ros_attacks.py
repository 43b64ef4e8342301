"""Attacks from a process on the same DDS domain (issue 12, the parts built so far), against
real nodes on loopback: forged actor broadcasts to an agent, forged and non-finite episodes on
``/global/*`` to the controller. Each attack must leave the node running and take nothing
forged in."""
from __future__ import annotations

import json
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from test_ros_system import domain, probe, procs, spin_until, TEST  # noqa: E402,F401
from test_ros_units import _broadcast, _forged  # noqa: E402

from uav_wet.experience import read_experience  # noqa: E402
from uav_wet.params import load_params  # noqa: E402
from uav_wet.sim import VecEnv  # noqa: E402

pytestmark = pytest.mark.ros


def _spin_for(ex, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.02)


def test_forged_actor_broadcasts_neither_stop_nor_steer_an_agent(procs, probe, tmp_path):  # noqa: F811
    """A bad config, a malformed scenario, NaN weights, bytes that are no safetensors, and a far
    version of the run in use: each refused and counted; the agent keeps running and takes the
    controller's next real versions."""
    import copy

    from safetensors.numpy import load
    from std_msgs.msg import Int64, UInt8MultiArray

    from uav_wet.marl.weights import decode_weights
    from uav_wet_ros import interface as itf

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
    config = decode_weights(_broadcast(params, 1)).config
    two = copy.deepcopy(config)
    two['scenario']['n_uavs'] = 'two'
    nan = dict(load(_broadcast(params, 1)))
    next(iter(nan.values())).flat[0] = np.nan

    def send(data: bytes, wait: float = 0.6) -> None:
        pub.publish(UInt8MultiArray(data=data))
        _spin_for(ex, wait)

    forged = [_forged(params, 2, config={}), _forged(params, 2, config=two),
              _forged(params, 2, arrays=nan), b'\x07' * 64]
    send(_broadcast(params, 1), 0.0)  # the controller's first version (and a warm agent)
    spin_until(ex, lambda: versions and versions[-1] == 1, 30, 'version 1 taken')
    for data in forged:
        send(data)
    send(_broadcast(params, 10**15))  # the run in use, far ahead: refused
    send(_broadcast(params, 2, seed=1), 0.0)
    spin_until(ex, lambda: versions[-1] == 2, 30, 'version 2 taken after the forgeries')
    assert agent.poll() is None, procs.log(agent)
    assert procs.stop(agent) == 0  # its stats are written at exit
    assert json.loads(stats.read_text())['weights_refused'] == len(forged) + 1
    log = procs.log(agent)
    assert 'Traceback' not in log and 'bad scenario' in log


def test_forged_and_non_finite_episodes_never_reach_the_file(procs, probe, tmp_path):  # noqa: F811
    """A process publishing whole episodes on /global/* and iot/positions: one with a reward of
    1e6 in every slot, one with a NaN observation and a changed reward (its other slots are true
    transitions), one true: the controller records no slot that is not what the model does
    (each counted as invalid), and every true one."""
    from std_msgs.msg import Float64MultiArray

    from uav_wet_ros import interface as itf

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
        dev_pub.publish(itf.tagged_array((run, 0, 0), env.device_xy[0], ('device', 'xy')))
        action = np.tile([0.0, 0.0, 1.0], (s.n_uavs, 1))
        for t in range(s.n_slots):
            nxt, rew = env.step(action[None])[:2]
            o, r = spoil(t, obs.copy(), rew[0].copy())
            pubs[itf.GLOBAL_OBSERVATION].publish(itf.tagged_array((run, 0, t), o, ('uav', 's')))
            pubs[itf.GLOBAL_ACTION].publish(itf.tagged_array(
                (run, 0, t), np.column_stack([action, np.zeros(s.n_uavs)]), ('uav', 'a')))
            pubs[itf.GLOBAL_REWARD].publish(itf.tagged_array((run, 0, t), r, ('uav',)))
            obs = nxt[0]
            ex.spin_once(timeout_sec=0.0)
        pubs[itf.GLOBAL_OBSERVATION].publish(itf.tagged_array((run, 0, s.n_slots), obs,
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
