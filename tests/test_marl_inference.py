"""The deployed numpy actor: the same numbers as the torch training code (to float32 rounding),
its single-UAV path bit for bit its batch row, a torch-free import path, bad weight files."""
import json
import math
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from safetensors.numpy import load_file, save_file
import torch

from uav_wet.act.mlp_actor import env_action, features, NumpyActor, SPEED_MAPS
from uav_wet.act.policy_files import load_numpy_actor, load_policy
from uav_wet.errors import UserError
from uav_wet.marl.export import save_policy
from uav_wet.marl.networks import Actor, actor_input, ObsConfig
from uav_wet.params import load_params, Params
from uav_wet.sim import VecEnv

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[1]
P = Params()  # the test scenario: 2 UAVs, 3 devices, 200 m
TRAIN = load_params(REPO / 'params' / 'paper_train.yaml')  # 4 UAVs, 6 devices, 400 m


def random_states(params: Params, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Raw local states (n, U, M) and device positions (n, I, 2) over and beyond their ranges
    (negative HoE included, which the features clamp)."""
    rng = np.random.default_rng(seed)
    s, e = params.scenario, params.energy
    i = s.n_devices
    obs = np.empty((n, s.n_uavs, params.obs_dim))
    obs[..., 0:2] = rng.uniform(-10, 1.05 * np.array(s.area), (n, s.n_uavs, 2))
    obs[..., 2:2 + i] = rng.uniform(-1, s.n_slots, (n, s.n_uavs, i))
    obs[..., 2 + i:2 + 2 * i] = rng.uniform(0, 2 * e.device_threshold, (n, s.n_uavs, i))
    obs[..., 2 + 2 * i] = rng.uniform(0, e.uav_battery_max, (n, s.n_uavs))
    dev = rng.uniform(0, s.area, (n, i, 2))
    return obs, dev


@pytest.mark.parametrize('mode', ['device_xy', 'paper'])
@pytest.mark.parametrize('near_scale', [10.0, 3.0])
def test_features_numpy_equal_torch(mode, near_scale):
    cfg = ObsConfig.from_params(P, mode, near_scale)
    obs, dev = random_states(P, 500, 1)
    got = features(obs.astype(np.float32), dev.astype(np.float32), cfg)
    want = actor_input(obs, dev, cfg).numpy()
    assert got.dtype == np.float32 and got.shape == want.shape == (500, 2, cfg.dim)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize('speed_map', SPEED_MAPS)
@pytest.mark.parametrize('heading_scale', [1.0, 2.0, 1.5])
@pytest.mark.parametrize('dtype', [np.float32, np.float64])
def test_env_action_numpy_equal_torch(speed_map, heading_scale, dtype):
    rng = np.random.default_rng(2)
    a = rng.uniform(-1, 1, (4000, 3)).astype(dtype)
    a[:6, 0] = a[:6, 1] = [-1, -0.5, 0, 0.25, 0.5, 1]  # edges and wrap points
    actor = Actor(1, 2, (4,), 20.0, heading_scale, speed_map)
    got = env_action(a, 20.0, heading_scale, speed_map)
    want = actor.to_env(torch.from_numpy(a)).numpy()
    assert got.dtype == want.dtype == dtype
    np.testing.assert_allclose(got[:, [0, 2]], want[:, [0, 2]], rtol=1e-6, atol=1e-6)
    turn = np.remainder(got[:, 1] - want[:, 1] + math.pi, 2 * math.pi) - math.pi  # -pi == pi
    np.testing.assert_allclose(turn, 0.0, atol=1e-6)
    assert np.abs(got[:, 1]).max() <= math.pi + 1e-6 and got[:, 0].min() >= 0.0


def saved_actor(params: Params, folder: Path, hidden: tuple[int, ...], mode: str = 'device_xy',
                heading_scale: float = 1.0, speed_map: str = 'affine',
                seed: int = 0) -> tuple[Actor, ObsConfig, Path]:
    torch.manual_seed(seed)
    obs_cfg = ObsConfig.from_params(params, mode)
    actor = Actor(params.scenario.n_uavs, obs_cfg.dim, hidden, params.scenario.max_speed,
                  heading_scale, speed_map)
    save_policy(folder, actor, obs_cfg, {'params_digest': params.digest(), 'method': 'test'})
    return actor, obs_cfg, folder


@pytest.mark.parametrize('mode', ['device_xy', 'paper'])
@pytest.mark.parametrize('heading_scale, speed_map', [(1.0, 'affine'), (2.0, 'relu'),
                                                      (1.0, 'cartesian')])
def test_numpy_actor_equals_torch_actor(tmp_path, mode, heading_scale, speed_map):
    actor, obs_cfg, folder = saved_actor(P, tmp_path / 'p', (64, 64, 64), mode, heading_scale,
                                         speed_map)
    numpy_actor = load_numpy_actor(folder)
    obs, dev = random_states(P, 300, 3)
    got = numpy_actor.act(obs, dev)
    with torch.no_grad():
        x = actor_input(obs, dev, obs_cfg).transpose(0, 1)
        want = actor.to_env(actor.deterministic(x)).transpose(0, 1).numpy()
    assert got.shape == (300, 2, 3) and got.dtype == np.float64
    np.testing.assert_allclose(got[..., [0, 2]], want[..., [0, 2]], rtol=1e-5, atol=1e-5)
    turn = np.remainder(got[..., 1] - want[..., 1] + math.pi, 2 * math.pi) - math.pi
    np.testing.assert_allclose(turn, 0.0, atol=1e-5)


@pytest.mark.parametrize('params, hidden', [(P, (256, 256, 256)), (TRAIN, (256, 256, 256)),
                                            (P, (128, 128))])
def test_act_one_is_bitwise_row_k_of_one_environment(tmp_path, params, hidden):
    """What makes the ROS lockstep episode equal ``uav-wet evaluate``: agent k's own path gives
    the bits of row k of the (1, U) batch, over a roll-out and over random states."""
    _, _, folder = saved_actor(params, tmp_path / 'p', hidden, heading_scale=2.0)
    actor = load_policy(folder, params).actor
    env = VecEnv(params, 1, seed=4)
    obs = env.reset()
    states = [(obs, env.device_xy.copy())]
    for _ in range(40):
        obs, *_ = env.step(actor.act(obs, env.device_xy))
        states.append((obs, env.device_xy.copy()))
    rnd_obs, rnd_dev = random_states(params, 100, 5)
    states += [(rnd_obs[j:j + 1], rnd_dev[j:j + 1]) for j in range(100)]
    for obs, dev in states:
        full = actor.act(obs, dev)
        one = np.stack([actor.act_one(k, obs[0, k], dev[0])
                        for k in range(params.scenario.n_uavs)])
        np.testing.assert_array_equal(one, full[0])


def test_deployed_inference_never_imports_torch(tmp_path):
    _, _, folder = saved_actor(P, tmp_path / 'p', (32, 32))
    code = (
        'import sys\n'
        'import numpy as np\n'
        'from uav_wet.act.policy_files import load_policy\n'
        'from uav_wet.params import Params\n'
        f'actor = load_policy({str(folder)!r}, Params()).actor\n'
        'obs, dev = np.zeros((1, 2, 9)), np.ones((1, 3, 2))\n'
        'assert actor.act(obs, dev).shape == (1, 2, 3)\n'
        'assert actor.act_one(1, obs[0, 1], dev[0]).shape == (3,)\n'
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'torch'))\n"
    )
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == '[]'


def test_weights_that_do_not_fit_the_config_are_refused(tmp_path):
    _, _, folder = saved_actor(P, tmp_path / 'p', (32, 32))
    arrays = load_file(folder / 'actor.safetensors')
    arrays['net.layers.1.weight'] = arrays['net.layers.1.weight'][:, :, :16].copy()
    del arrays['net.layers.2.bias']
    save_file(arrays, folder / 'actor.safetensors')
    with pytest.raises(UserError, match='do not match their tensors_sha256'):
        load_policy(folder, P)
    # a policy.json of before the checksum: the shapes are still checked against the config
    cfg = json.loads((folder / 'policy.json').read_text())
    del cfg['tensors_sha256']
    (folder / 'policy.json').write_text(json.dumps(cfg))
    with pytest.raises(UserError, match='do not match its config') as exc:
        load_policy(folder, P)
    assert 'missing net.layers.2.bias' in str(exc.value)
    assert 'net.layers.1.weight has shape (2, 32, 16), config says (2, 32, 32)' in str(exc.value)


def test_corrupted_or_non_finite_policy_weights_are_refused(tmp_path):
    """A policy whose weight bytes were changed (one byte of the data) is refused by its
    checksum; one with NaN weights (checksum and all, as a diverged training writes it) is
    refused as non-finite; both name the file."""
    from uav_wet.act.policy_files import write_policy_files

    _, _, folder = saved_actor(P, tmp_path / 'p', (32, 32))
    w = folder / 'actor.safetensors'
    data = bytearray(w.read_bytes())
    data[-5] ^= 0x40  # inside the last tensor
    w.write_bytes(bytes(data))
    with pytest.raises(UserError, match=r"actor\.safetensors' do not match their tensors_sha"):
        load_policy(folder, P)
    _, _, folder = saved_actor(P, tmp_path / 'q', (32, 32))
    cfg = json.loads((folder / 'policy.json').read_text())
    arrays = load_file(folder / 'actor.safetensors')
    arrays['net.layers.0.bias'][0, 0, 3] = np.nan
    write_policy_files(folder, cfg, arrays)
    with pytest.raises(UserError, match=r"q/actor\.safetensors': non-finite or non-float values "
                                        r"in net\.layers\.0\.bias"):
        load_policy(folder, P)


def test_numpy_actor_refuses_unknown_speed_map():
    layer = (np.zeros((1, 2, 6), np.float32), np.zeros((1, 1, 6), np.float32))
    with pytest.raises(ValueError, match='speed_map'):
        NumpyActor([layer], ObsConfig.from_params(P), 20.0, speed_map='cubic')
