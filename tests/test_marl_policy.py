"""Policy files: save -> load -> same action, the ROS agent's single-UAV path, refusals."""
import json
import time

import numpy as np
import pytest
import torch

from uav_wet.act.policy_files import load_policy
from uav_wet.errors import UserError
from uav_wet.marl.export import load_actor, save_policy
from uav_wet.marl.magrl import Magrl
from uav_wet.marl.networks import ObsConfig
from uav_wet.marl.settings import Args
from uav_wet.params import Params
from uav_wet.sim import VecEnv

torch.set_num_threads(1)

P = Params()


@pytest.fixture(scope='module')
def saved(tmp_path_factory):
    torch.manual_seed(0)
    learner = Magrl(ObsConfig.from_params(P), Args(width=64, depth=4, att_dim=8,
                                                   global_hidden=16), 20.0)
    folder = tmp_path_factory.mktemp('pol') / 'policy'
    save_policy(folder, learner.actor, learner.obs_config,
                {'params_digest': P.digest(), 'method': 'magrl', 'seed': 0,
                 'command': 'test', 'training_time_s': 1.0})
    return learner, folder


def test_files_and_config(saved):
    _, folder = saved
    assert sorted(p.name for p in folder.iterdir()) == ['actor.safetensors', 'policy.json']
    cfg = json.loads((folder / 'policy.json').read_text())
    assert cfg['scenario'] == {'n_uavs': 2, 'n_devices': 3, 'area': [200.0, 200.0],
                               'n_slots': 100, 'params_digest': P.digest()}
    assert cfg['obs']['mode'] == 'device_xy' and cfg['actor']['hidden'] == [64, 64, 64]
    assert cfg['method'] == 'magrl' and cfg['seed'] == 0 and cfg['command'] == 'test'


@pytest.mark.parametrize('which', ['folder', 'json', 'safetensors'])
def test_save_load_same_action(saved, which):
    learner, folder = saved
    path = {'folder': folder, 'json': folder / 'policy.json',
            'safetensors': folder / 'actor.safetensors'}[which]
    policy = load_policy(path, P)
    env = VecEnv(P, 7, seed=5)
    obs = env.reset()
    policy.reset(7)
    got = policy.act(obs, env.state.device_xy, env.state.t)
    want, _, _ = learner.act(obs, env.device_xy, deterministic=True)
    assert got.shape == (7, 2, 3) and got.dtype == np.float64
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
    # The policy interface drives the environment.
    env.step(got)


def test_act_one_is_row_k_of_the_batch_and_fast(saved):
    """The ROS agent's single-UAV path: bit for bit its row of one environment's batch."""
    _, folder = saved
    actor = load_policy(folder, P).actor
    env = VecEnv(P, 3, seed=9)
    obs = env.reset()
    for n in range(3):
        full = actor.act(obs[n:n + 1], env.device_xy[n:n + 1])
        for k in range(2):
            np.testing.assert_array_equal(actor.act_one(k, obs[n, k], env.device_xy[n]),
                                          full[0, k])
    with pytest.raises(ValueError, match='out of range'):
        actor.act_one(2, obs[0, 0], env.device_xy[0])
    times = []
    for _ in range(200):
        t0 = time.perf_counter()
        actor.act_one(1, obs[0, 1], env.device_xy[0])
        times.append(time.perf_counter() - t0)
    assert np.median(times) < 1e-3


def test_load_actor_round_trips_the_torch_weights(saved):
    learner, folder = saved
    loaded = load_actor(folder)
    assert loaded.obs_config == learner.obs_config
    for key, value in learner.actor.state_dict().items():
        assert torch.equal(loaded.actor.state_dict()[key], value), key


@pytest.mark.parametrize('change, word', [
    ({'scenario': {'n_uavs': 4}}, 'n_uavs 2 (policy) vs 4'),
    ({'scenario': {'n_devices': 6}}, 'n_devices 3 (policy) vs 6'),
    ({'scenario': {'area': [400.0, 400.0]}}, 'area [200.0, 200.0] (policy) vs [400.0, 400.0]'),
    ({'energy': {'uav_battery_min': 10000.0}}, 'params digest'),
])
def test_mismatched_scenario_is_refused(saved, change, word):
    _, folder = saved
    with pytest.raises(UserError, match='different scenario') as exc:
        load_policy(folder, P.replace(**change))
    assert word in str(exc.value)


def test_non_strict_load_ignores_only_the_digest(saved):
    _, folder = saved
    load_policy(folder, P.replace(energy={'uav_battery_min': 10000.0}), strict=False)
    with pytest.raises(UserError):
        load_policy(folder, P.replace(scenario={'n_uavs': 3}), strict=False)


def test_bad_files_are_user_errors(tmp_path, saved):
    with pytest.raises(UserError, match='do not exist|cannot read'):
        load_policy(tmp_path, P)
    (tmp_path / 'policy.json').write_text('{not json')
    with pytest.raises(UserError, match='not valid JSON'):
        load_policy(tmp_path, P)
    (tmp_path / 'policy.json').write_text(json.dumps({'format': 'other'}))
    with pytest.raises(UserError):
        load_policy(tmp_path / 'policy.json', P)
    with pytest.raises(UserError, match='neither'):
        load_policy(tmp_path / 'weights.pt', P)
