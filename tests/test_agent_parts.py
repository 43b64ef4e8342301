"""The UAV agent's parts without a running graph: its UAV index from the namespace, the decider
that explores in training and switches weight versions, and forged actor broadcasts refused."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from support import broadcast, forged

from uav_wet.errors import UserError
from uav_wet.params import load_params

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize('ns,given,want', [('/uav0', -1, 0), ('/uav1', -1, 1),
                                           ('/sim3/uav1', -1, 1), ('/', 1, 1)])
def test_uav_index(ns, given, want):
    from uav_wet_ros.uav_agent import uav_index
    assert uav_index(ns, given, 2) == want


@pytest.mark.parametrize('ns,given,match', [('/', -1, 'namespace'), ('/uav2', -1, 'out of range'),
                                            ('/uavx', -1, 'namespace'), ('/', 5, 'out of range')])
def test_uav_index_refused(ns, given, match):
    from uav_wet_ros.uav_agent import uav_index
    with pytest.raises(UserError, match=match):
        uav_index(ns, given, 2)


def test_agent_decider_explores_in_training_and_switches_versions():
    from uav_wet.sim import VecEnv
    from uav_wet_ros.uav_agent import ActorDecider

    params = load_params(REPO / 'params' / 'paper_test.yaml')
    env = VecEnv(params, 1, seed=0)
    obs, dev = env.reset()[0, 1], env.device_xy[0]
    train = ActorDecider('', params, 1, explore=True, seed=3)
    assert not train.ready
    assert train.set_weights(broadcast(params, 1, explore='uniform')) == 1
    uniform = np.stack([train(obs, dev, 0, None) for _ in range(200)])
    assert uniform[:, 0].min() < 2.0 and uniform[:, 0].max() > 18.0  # speeds over [0, V_max]
    assert train.set_weights(broadcast(params, 2)) == 2
    sampled = np.stack([train(obs, dev, 0, None) for _ in range(50)])
    assert np.unique(sampled[:, 0]).size == 50  # a stochastic actor
    assert train.set_weights(broadcast(params, 1)) == 2  # an older version of the run: ignored
    assert train.set_weights(broadcast(params, 1, run=2)) == 1  # a new training run
    evaluation = ActorDecider('', params, 1, explore=False)
    evaluation.set_weights(broadcast(params, 5))
    a, b = evaluation(obs, dev, 0, None), evaluation(obs, dev, 0, None)
    np.testing.assert_array_equal(a, b)  # deterministic
    np.testing.assert_array_equal(a, evaluation.actor.act_one(1, obs, dev))
    other = params.replace(scenario={'n_devices': 4})
    with pytest.raises(UserError, match='another scenario'):
        evaluation.set_weights(broadcast(other, 6))
    assert evaluation.version == 5


def test_agent_refuses_forged_broadcasts_and_never_raises():
    """Forged /training/actor messages: each is refused with a UserError naming what is
    wrong, the actor in use stays; the node's callback counts it and never raises."""
    import copy
    from types import SimpleNamespace

    from safetensors.numpy import load
    from std_msgs.msg import UInt8MultiArray

    from uav_wet.act.weights import decode_weights, MAX_BYTES
    from uav_wet_ros.uav_agent import ActorDecider, UavAgent

    params = load_params(REPO / 'params' / 'paper_test.yaml')
    agent = ActorDecider('', params, 0, explore=True, max_step=10)
    assert agent.set_weights(broadcast(params, 1)) == 1
    config = decode_weights(broadcast(params, 1)).config
    arrays = dict(load(broadcast(params, 1)))
    two = copy.deepcopy(config)
    two['scenario']['n_uavs'] = 'two'
    nan = {k: v.copy() for k, v in arrays.items()}
    next(iter(nan.values())).flat[0] = np.nan
    cases = {
        'empty config': (forged(params, 2, config={}), 'bad scenario'),
        'n_uavs "two"': (forged(params, 2, config=two), 'bad scenario'),
        'NaN weights': (forged(params, 2, arrays=nan), 'non-finite'),
        'a far version': (broadcast(params, 10**15), 'max_version_step'),
        'missing layer': (forged(params, 2, arrays={'x': np.zeros(3, np.float32)}),
                          'do not match'),
        'no safetensors': (b'\x07' * 64, 'not an actor-weights message'),
    }
    for name, (data, why) in cases.items():
        with pytest.raises(UserError, match=why):
            agent.set_weights(data)
        assert (agent.version, agent.run) == (1, 1), name
    with pytest.raises(UserError, match='bytes refused'):
        agent.set_weights(b'\x00' * (MAX_BYTES + 1))
    # the node's callback: counted and logged, no exception whatever the bytes
    logged = []
    node = SimpleNamespace(decide=agent, weights_refused=0, get_logger=lambda: SimpleNamespace(
        error=lambda m, **kw: logged.append(m)))
    for data, _ in cases.values():
        UavAgent._on_weights(node, UInt8MultiArray(data=data))
    assert node.weights_refused == len(cases) == len(logged) and agent.version == 1
    assert agent.set_weights(broadcast(params, 11)) == 11  # within max_step: taken
    agent.set_weights = lambda data: 1 / 0  # a bug or a case not foreseen: still no raise
    UavAgent._on_weights(node, UInt8MultiArray(data=b'x'))
    assert node.weights_refused == len(cases) + 1 and 'ZeroDivisionError' in logged[-1]
