"""The MAGRL update: losses fall on a fixed batch, the switches of the four methods, soft updates,
the replay buffer, and the batched-vs-loop benchmark."""
import numpy as np
import pytest
import torch

from uav_wet.bench.train import bench_train
from uav_wet.marl.buffer import ReplayBuffer
from uav_wet.marl.magrl import Magrl, polyak_update
from uav_wet.marl.networks import ObsConfig
from uav_wet.marl.settings import Args, METHODS
from uav_wet.params import Params
from uav_wet.sim import VecEnv

torch.set_num_threads(1)

P = Params()
TINY = dict(width=32, depth=3, att_dim=8, global_hidden=32)


def _filled_buffer(n_steps=30, n_envs=4, seed=0):
    env = VecEnv(P, n_envs, seed=seed)
    rng = np.random.default_rng(seed)
    buf = ReplayBuffer(1000, 2, 3, seed=seed)
    obs = env.reset()
    z = env.similarity()
    for _ in range(n_steps):
        a = rng.uniform(-1, 1, (n_envs, 2, 3))
        dev = env.device_xy.copy()
        env_a = np.stack([(a[..., 0] + 1) * 10, a[..., 1] * np.pi, a[..., 2]], -1)
        nxt, r, term, trunc, info = env.step(env_a)
        buf.add(obs, a, r, info['final_obs'], z, info['final_similarity'], term, trunc, dev)
        obs, z = nxt, info['similarity']
    return buf


def _learner(global_training=True, seed=0, **kw):
    torch.manual_seed(seed)
    cfg = Args(**{**TINY, **kw})
    return Magrl(ObsConfig.from_params(P), cfg, P.scenario.max_speed,
                 global_training=global_training)


def test_buffer_shapes_wraparound_and_state_round_trip():
    buf = ReplayBuffer(10, 2, 3, seed=1)
    for k in range(4):  # 12 transitions into 10 slots
        n = 3
        buf.add(np.full((n, 2, 9), k), np.zeros((n, 2, 3)), np.full((n, 2), k),
                np.zeros((n, 2, 9)), np.zeros((n, 2, 2)), np.zeros((n, 2, 2)), np.zeros(n),
                np.ones(n), np.zeros((n, 3, 2)))
    assert len(buf) == 10 and buf.pos == 2
    assert buf.data['reward'][:2, 0].tolist() == [3, 3]  # the oldest were overwritten
    batch = buf.sample(5)
    assert batch.obs.shape == (5, 2, 9) and batch.device_xy.shape == (5, 3, 2)
    assert batch.obs.dtype == torch.float32
    other = ReplayBuffer(10, 2, 3, seed=99)
    other.load_state_dict(buf.state_dict())
    for a, b in zip(buf.sample(7), other.sample(7)):
        assert torch.equal(a, b)


@pytest.mark.parametrize('global_training', [True, False])
def test_losses_decrease_on_a_fixed_batch(global_training):
    # gamma = 0 fixes the Q targets (y = r, r_team) so that every loss can settle.
    learner = _learner(global_training, tau=0.9, lr=2e-3, actor_lr=1e-3, gamma=0.0)
    batch = _filled_buffer().sample(64)
    first = learner.update(batch)
    for k in range(300):
        last = learner.update(batch)
        if k == 50:
            mid = last
    assert last['q_loss'] < 0.05 * first['q_loss']
    assert last['v_loss'] < first['v_loss']
    assert last['actor_loss'] < mid['actor_loss']  # once Q has fitted, the actor improves on it
    if global_training:
        assert last['qg_loss'] < 0.05 * first['qg_loss']
        assert last['vg_loss'] < first['vg_loss']
    else:
        assert 'qg_loss' not in last and learner.glob is None and learner.epsilon == 1.0


def test_methods_switches():
    assert {m.name for m in METHODS.values()} == set(METHODS)
    assert METHODS['magrl'].use_hoe and METHODS['magrl'].global_training
    assert not METHODS['magrl-hoe'].use_hoe and METHODS['magrl-hoe'].global_training
    assert METHODS['magrl-g'].use_hoe and not METHODS['magrl-g'].global_training
    assert not METHODS['magrl-hoe-g'].use_hoe and not METHODS['magrl-hoe-g'].global_training


def test_update_trains_every_network_and_soft_updates_the_targets():
    learner = _learner(True, tau=0.999)
    before = {k: v.clone() for k, v in learner.state_dict().items()}
    learner.update(_filled_buffer().sample(32))
    after = learner.state_dict()
    for name in before:
        assert not torch.equal(before[name], after[name]), name  # online and targets all move
    # V_L1 moved by (1 - tau) of its distance to the just-updated V_L0 (paper's soft update).
    loc = learner.locals[0]
    k = 'net.layers.0.weight'
    expected = 0.999 * before[f'locals.0.v_target.{k}'] + 0.001 * loc.v.state_dict()[k]
    torch.testing.assert_close(loc.v_target.state_dict()[k], expected)


def test_polyak_update_formula():
    t, o = [torch.zeros(3)], [torch.ones(3)]
    polyak_update(t, o, 0.75)
    torch.testing.assert_close(t[0], torch.full((3,), 0.25))


def test_act_shapes_and_ranges():
    learner = _learner()
    env = VecEnv(P, 6, seed=3)
    obs = env.reset()
    action, norm, option = learner.act(obs, env.device_xy)
    assert action.shape == (6, 2, 3) and norm.shape == (6, 2, 3) and option is None
    assert (action[..., 0] >= 0).all() and (action[..., 0] <= 20).all()
    det1, _, _ = learner.act(obs, env.device_xy, deterministic=True)
    det2, _, _ = learner.act(obs, env.device_xy, deterministic=True)
    np.testing.assert_array_equal(det1, det2)


def test_loop_learner_matches_batched_shapes():
    torch.manual_seed(0)
    cfg = Args(**TINY)
    loop = Magrl(ObsConfig.from_params(P), cfg, 20.0, batched=False)
    assert len(loop.locals) == 2
    stats = loop.update(_filled_buffer(10).sample(16))
    assert set(stats) >= {'q_loss', 'v_loss', 'actor_loss', 'qg_loss', 'vg_loss'}
    with pytest.raises(RuntimeError):
        _ = loop.actor


def test_bench_train_reports_both_rates():
    """Both learners timed for at least ``seconds`` each, on the configuration asked for."""
    import time

    from uav_wet.marl.networks import hidden_sizes
    t0 = time.perf_counter()
    out = bench_train(seconds=0.05, n_uavs=2, n_devices=3, batch_size=16, width=16, depth=2)
    assert time.perf_counter() - t0 >= 2 * 0.05
    assert out['batched_updates_per_s'] > 0 and out['loop_updates_per_s'] > 0
    assert out['hidden'] == list(hidden_sizes(16, 2))
    assert (out['n_uavs'], out['n_devices'], out['batch_size']) == (2, 3, 16)
