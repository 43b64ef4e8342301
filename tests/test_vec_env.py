"""VecEnv: shapes, seeding, auto-reset, invariants, info, and agreement with the float64 path."""
import numpy as np
import pytest

from uav_wet.params import Params
from uav_wet.sim import initial_condition, InitialCondition, VecEnv
from uav_wet.sim.model import Model
from uav_wet.sim.replay import replay

TRAIN = Params().replace(scenario={'n_uavs': 4, 'n_devices': 6, 'area': [400.0, 400.0]})


def random_actions(rng, n, u, vmax=20.0):
    a = rng.uniform(-1.0, 1.0, (n, u, 3))
    a[..., 0] = (a[..., 0] + 1.0) * vmax / 2
    a[..., 1] *= np.pi
    return a


def test_shapes_and_info():
    env = VecEnv(TRAIN, n_envs=8, seed=0)
    obs = env.reset()
    assert obs.shape == (8, 4, 15) and obs.dtype == np.float32
    obs, r, term, trunc, info = env.step(random_actions(np.random.default_rng(0), 8, 4))
    assert obs.shape == (8, 4, 15) and r.shape == (8, 4)
    assert term.shape == trunc.shape == (8,) and not term.any() and not trunc.any()
    assert info['similarity'].shape == (8, 4, 4)
    assert info['satisfied'].shape == (8, 6) and info['uav_battery'].shape == (8, 4)
    for k in ('h_total', 'hoe_area', 'collisions', 'out_of_area', 'slots_to_all_satisfied',
              'episode_return', 'done'):
        assert info[k].shape == (8,), k


def test_initial_conditions_are_uniform_in_range():
    env = VecEnv(TRAIN, n_envs=4096, seed=1)
    env.reset()
    s = env.state
    assert (s.uav_xy >= 0).all() and (s.uav_xy <= 400).all()
    assert (s.device_xy >= 0).all() and (s.device_xy <= 400).all()
    assert (s.device_battery >= 2).all() and (s.device_battery <= 5).all()
    assert abs(s.device_xy.mean() - 200) < 3 and abs(s.device_battery.mean() - 3.5) < 0.02
    assert (s.uav_battery == 140000).all() and (s.hoe == 1).all()


def test_same_seed_same_result_and_different_seed_differs():
    def run(seed):
        env = VecEnv(TRAIN, n_envs=16, seed=seed)
        obs = [env.reset()]
        rng = np.random.default_rng(5)
        for _ in range(150):
            obs.append(env.step(random_actions(rng, 16, 4))[0])
        return np.stack(obs)
    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_auto_reset_and_episode_stats():
    p = TRAIN.replace(scenario={'n_slots': 10})
    env = VecEnv(p, n_envs=4, seed=0)
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(10):
        obs, _, _, trunc, info = env.step(random_actions(rng, 4, 4))
    assert trunc.all() and info['done'].all()
    # the returned obs is the new episode's start: full UAV batteries, initial HoE
    assert (obs[:, :, -1] == 140000).all()
    assert not np.array_equal(obs, info['final_obs'])
    assert (env.state.t == 0).all()
    hoe = info['final_obs'][:, 0, 2:8]
    assert (hoe >= 0).all()
    obs, _, _, trunc, info = env.step(random_actions(rng, 4, 4))
    assert not trunc.any() and (env.state.t == 1).all()


def test_invariants_over_random_rollouts():
    env = VecEnv(TRAIN, n_envs=64, seed=2, dtype=np.float64)
    env.reset()
    rng = np.random.default_rng(2)
    prev_dev = env.state.device_battery.copy()
    prev_uav = env.state.uav_battery.copy()
    for _ in range(99):
        env.step(random_actions(rng, 64, 4))
        s = env.state
        assert (s.uav_xy >= 0).all() and (s.uav_xy <= 400).all()
        assert (s.device_battery >= prev_dev).all()  # devices only charge
        assert (s.device_battery <= 20).all()
        assert (s.uav_battery < prev_uav).all()  # flying or hovering always costs energy
        assert ((s.hoe == 0) == (s.device_battery >= 10)).all()
        prev_dev, prev_uav = s.device_battery.copy(), s.uav_battery.copy()


def test_non_finite_actions_raise_and_change_nothing():
    env = VecEnv(TRAIN, n_envs=3, seed=0)
    env.reset()
    before = [a.copy() for a in env.state]
    a = random_actions(np.random.default_rng(0), 3, 4)
    a[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match='environment 1, UAV 2'):
        env.step(a)
    a[1, 2, 0] = np.inf
    with pytest.raises(ValueError, match='finite'):
        env.step(a)
    for x, y in zip(before, env.state):
        np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match='shape'):
        env.step(np.zeros((3, 4, 2)))


def test_batched_float64_equals_replay_reference():
    """VecEnv and `replay` step the same model: identical float64 trajectories."""
    t_slots = 30
    p = TRAIN.replace(scenario={'n_slots': t_slots})
    ics = [initial_condition(p, s) for s in range(5)]
    rng = np.random.default_rng(7)
    acts = random_actions(rng, t_slots * 5, 4).reshape(t_slots, 5, 4, 3)
    env = VecEnv(p, n_envs=5, dtype=np.float64, auto_reset=False)
    env.reset(init=InitialCondition(*(np.stack(x) for x in zip(*ics))))
    xs, rs = [env.state.uav_xy.copy()], []
    for t in range(t_slots):
        _, r, _, _, info = env.step(acts[t])
        xs.append(env.state.uav_xy.copy())
        rs.append(r)
    for k in range(5):
        out = replay(p, ics[k], acts[:, k])
        np.testing.assert_allclose(out['uav_xy'], np.stack(xs)[:, k], rtol=0, atol=1e-9)
        np.testing.assert_allclose(out['reward'], np.stack(rs)[:, k], rtol=1e-9, atol=1e-12)
        assert out['h_total'] == pytest.approx(info['h_total'][k])
    assert info['done'].all()


def test_float32_tracks_float64():
    env32 = VecEnv(TRAIN, n_envs=32, seed=9, dtype=np.float32)
    env64 = VecEnv(TRAIN, n_envs=32, seed=9, dtype=np.float64)
    env32.reset()
    env64.reset()
    rng = np.random.default_rng(1)
    for _ in range(50):
        a = random_actions(rng, 32, 4)
        o32 = env32.step(a)[0]
        o64 = env64.step(a)[0]
    np.testing.assert_allclose(o32, o64, rtol=1e-3, atol=0.05)


def test_similarity_matches_model():
    env = VecEnv(TRAIN, n_envs=4, seed=0)
    env.reset()
    z = env.similarity()
    xy = env.state.uav_xy.astype(np.float64)
    d2 = ((xy[:, 0] - xy[:, 1]) ** 2).sum(-1)
    np.testing.assert_allclose(z[:, 0, 1], np.exp(-d2 / 200.0), rtol=1e-5, atol=1e-30)
    assert isinstance(env.model, Model)
