"""Training-only reward shaping: the potential's invariants and a smoke run with it on."""
from pathlib import Path

import numpy as np
import pytest
import torch

from uav_wet.errors import UserError
from uav_wet.marl.learner import shaping_potential
from uav_wet.marl.settings import Args
from uav_wet.marl.train import train
from uav_wet.params import load_params

ROOT = Path(__file__).resolve().parents[1]
PARAMS = load_params(ROOT / 'params/paper_test.yaml')


def obs_of(uav_xy, battery):
    """Raw local states (1, U, 2I+3) for 3 devices with the given batteries."""
    o = np.zeros((1, len(uav_xy), 9))
    o[0, :, 0:2] = uav_xy
    o[0, :, 5:8] = battery
    return o


DEV = np.array([[[50.0, 50.0], [150.0, 50.0], [100.0, 180.0]]])


def test_potential_rises_toward_the_nearest_unsatisfied_device():
    far = shaping_potential(obs_of([[10, 10], [190, 190]], [4, 4, 4]), DEV, PARAMS, 5.0, 1.0)
    near = shaping_potential(obs_of([[45, 45], [190, 190]], [4, 4, 4]), DEV, PARAMS, 5.0, 1.0)
    assert near[0, 0] > far[0, 0] and near[0, 1] == far[0, 1]


def test_satisfying_a_device_never_lowers_the_potential_and_all_satisfied_is_zero():
    rng = np.random.default_rng(0)
    for _ in range(200):
        xy = rng.uniform(0, 200, (2, 2))
        b = rng.uniform(2, 9.99, 3)
        before = shaping_potential(obs_of(xy, b), DEV, PARAMS, 5.0, 1.0)
        b2 = b.copy()
        b2[rng.integers(3)] = 10.0  # one device reaches B^thr
        after = shaping_potential(obs_of(xy, b2), DEV, PARAMS, 5.0, 1.0)
        assert (after >= before).all()
    done = shaping_potential(obs_of([[0, 0], [5, 5]], [10, 12, 20]), DEV, PARAMS, 5.0, 1.0)
    np.testing.assert_array_equal(done, 0.0)


def test_smoke_run_with_shaping_and_cartesian_actions(tmp_path):
    torch.set_num_threads(1)
    args = Args(params=str(ROOT / 'params/paper_test.yaml'), out=str(tmp_path / 'run'),
                episodes=16, n_envs=4, learning_starts=200, width=16, depth=2, att_dim=8,
                global_hidden=16, batch_size=32, eval_every=0, eval_episodes=2,
                speed_map='cartesian', shaping_k=5.0, shaping_gamma=1.0, shaping_charge=1.0,
                progress=False, tensorboard=False)
    train(args)
    assert (tmp_path / 'run' / 'policy' / 'actor.safetensors').exists()


def test_bad_shaping_arguments(tmp_path):
    with pytest.raises(UserError, match='shaping-k'):
        train(Args(params=str(ROOT / 'params/paper_test.yaml'), out=str(tmp_path / 'r'),
                   shaping_k=-1.0))
