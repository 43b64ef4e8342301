"""The PettingZoo adapter passes PettingZoo's own API and seed tests."""
from pathlib import Path

import numpy as np
from pettingzoo.test import parallel_api_test, parallel_seed_test
import pytest

from uav_wet.params import load_params, Params
from uav_wet.sim import parallel_env

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize('name', ['paper_test', 'paper_train'])
def test_parallel_api(name):
    env = parallel_env(load_params(ROOT / f'params/{name}.yaml'))
    parallel_api_test(env, num_cycles=120)


def test_parallel_seed():
    parallel_seed_test(lambda: parallel_env(Params()), num_cycles=120)


def test_episode_runs_to_truncation_and_state():
    env = parallel_env(Params().replace(scenario={'n_slots': 5}))
    obs, infos = env.reset(seed=3)
    assert set(obs) == {'uav0', 'uav1'} and obs['uav0'].shape == (9,)
    assert env.state().shape == (18,)
    for _ in range(5):
        obs, rew, term, trunc, info = env.step(
            {a: env.action_space(a).sample() for a in env.agents})
    assert all(trunc.values()) and not any(term.values()) and env.agents == []
    with pytest.raises(RuntimeError, match='reset'):
        env.step({})
    obs2, _ = env.reset(seed=3)
    env3 = parallel_env(Params().replace(scenario={'n_slots': 5}))
    obs3, _ = env3.reset(seed=3)
    np.testing.assert_array_equal(obs2['uav1'], obs3['uav1'])
