"""MAGRL networks: shapes, action ranges, log-densities, eq. (13)'s attention and the features."""
import math

import numpy as np
import pytest
import torch

from uav_wet.marl.networks import (
    Actor,
    actor_input,
    BatchedMLP,
    GlobalCritic,
    hidden_sizes,
    ObsConfig,
    TwinQ,
    VNet,
    ZAttention,
)
from uav_wet.params import Params
from uav_wet.sim import VecEnv

torch.set_num_threads(1)

P = Params()  # the test scenario: 2 UAVs, 3 devices, 200 m


@pytest.mark.parametrize('mode, extra', [('device_xy', 12), ('paper', 0)])
def test_actor_input_shape_and_scales(mode, extra):
    cfg = ObsConfig.from_params(P, mode)
    env = VecEnv(P, 5, seed=0)
    obs = env.reset()
    x = actor_input(obs, env.device_xy, cfg)
    assert x.shape == (5, 2, P.obs_dim + extra) and x.dtype == torch.float32
    assert cfg.dim == P.obs_dim + extra
    assert x.abs().max() <= 2.0 + 1e-6  # every feature of order 1
    # B_u starts full -> 1; B_i / B^thr - 1 in [-0.8, -0.5] for B_i[0] in [2, 5].
    assert torch.allclose(x[..., P.obs_dim - 1], torch.ones(5, 2))
    b = x[..., 2 + 3:2 + 6]
    assert b.min() >= -0.8 - 1e-6 and b.max() <= -0.5 + 1e-6
    if mode == 'device_xy':
        rel = (env.device_xy[:, None] - env.state.uav_xy[:, :, None]) / 200.0  # (n, U, I, 2)
        np.testing.assert_allclose(x[..., P.obs_dim:P.obs_dim + 6].numpy(),
                                   rel.reshape(5, 2, 6), atol=1e-5)


def test_obs_config_round_trip_and_bad_mode():
    cfg = ObsConfig.from_params(P, 'paper', near_scale=3.0)
    assert ObsConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match='obs_mode'):
        ObsConfig.from_params(P, 'nonsense')


def test_hidden_sizes_reads_four_layers():
    assert hidden_sizes(256, 4) == (256, 256, 256)


def test_actor_ranges_and_log_prob():
    torch.manual_seed(0)
    u, b, f = 3, 64, 7
    actor = Actor(u, f, (32, 32), max_speed=20.0)
    x = torch.randn(u, b, f) * 3
    a, logp = actor.sample(x)
    assert a.shape == (u, b, 3) and logp.shape == (u, b)
    assert a.abs().max() <= 1.0
    env = actor.to_env(a)
    assert env[..., 0].min() >= 0 and env[..., 0].max() <= 20.0
    assert env[..., 1].abs().max() <= math.pi
    # Same density as torch's tanh-transformed Normal, evaluated at the sampled pre-squash value.
    mean, log_std = actor(x)
    u_pre = torch.atanh(a.clamp(-1 + 1e-6, 1 - 1e-6)).double()
    base = torch.distributions.Normal(mean.double(), log_std.exp().double())
    ref = (base.log_prob(u_pre) - torch.log1p(-torch.tanh(u_pre) ** 2)).sum(-1)
    ok = a.abs().max(-1).values < 0.999  # away from saturation, where atanh is ill-conditioned
    torch.testing.assert_close(logp.double()[ok], ref[ok], atol=1e-3, rtol=1e-4)
    assert torch.equal(actor.deterministic(x), torch.tanh(mean))


def test_batched_members_are_independent_and_sliceable():
    torch.manual_seed(1)
    mlp = BatchedMLP(4, 5, (16, 16), 2)
    x = torch.randn(4, 10, 5)
    y = mlp(x)
    for k in range(4):
        torch.testing.assert_close(mlp.member(k, x[k]), y[k])
    # Changing agent 2's input changes only agent 2's output.
    x2 = x.clone()
    x2[2] += 1.0
    y2 = mlp(x2)
    assert torch.equal(y2[[0, 1, 3]], y[[0, 1, 3]]) and not torch.equal(y2[2], y[2])


def test_critic_shapes():
    torch.manual_seed(2)
    u, b, f = 4, 8, 9
    x, a, z = torch.randn(u, b, f), torch.rand(u, b, 3) * 2 - 1, torch.rand(b, u, u)
    assert TwinQ(u, f, (16,))(x, a).shape == (2, u, b)
    assert VNet(u, f, (16,))(x).shape == (u, b)
    qg = GlobalCritic(u, f, 8, 16, with_action=True)
    vg = GlobalCritic(u, f, 8, 16, with_action=False)
    xb, ab = x.transpose(0, 1), a.transpose(0, 1)
    assert qg(xb, z, ab).shape == (b,) and vg(xb, z).shape == (b,)


def test_detached_forward_gives_no_weight_gradient():
    q = TwinQ(2, 3, (8,))
    a = torch.zeros(2, 4, 3, requires_grad=True)
    q(torch.randn(2, 4, 3), a, detached=True).sum().backward()
    assert a.grad is not None and all(p.grad is None for p in q.parameters())


def _similarity(xy):
    d2 = ((xy[:, :, None] - xy[:, None]) ** 2).sum(-1)
    z = torch.exp(-d2 / 200.0)
    idx = torch.arange(xy.shape[1])
    z[:, idx, idx] = 0.0
    z[:, idx, idx] = z.sum(-1)
    return z


def test_attention_far_uav_attends_uniformly():
    """Eq. (13): the logits are multiplied element-wise by Z, so a UAV whose row of Z is ~0
    (far from every other, degree ~0) attends uniformly to all U UAVs."""
    torch.manual_seed(3)
    att = ZAttention(7, 16, 7)
    xy = torch.tensor([[[0.0, 0.0], [5.0, 3.0], [8.0, -4.0], [500.0, 500.0]]])
    z = _similarity(xy)
    o = torch.randn(1, 4, 7) * 5
    w = att.weights(o, z)[0]
    torch.testing.assert_close(w.sum(-1), torch.ones(4))
    torch.testing.assert_close(w[3], torch.full((4,), 0.25), atol=1e-6, rtol=0)
    assert w[:3].std(dim=-1).min() > 1e-3  # close UAVs do not attend uniformly
    # o~ = W_att W_v' + W_v'
    v = att.w_v(o)
    torch.testing.assert_close(att(o, z), w[None] @ v + v)


def test_attention_with_zero_similarity_is_uniform_everywhere():
    att = ZAttention(5, 4, 5)
    w = att.weights(torch.randn(6, 3, 5), torch.zeros(6, 3, 3))
    torch.testing.assert_close(w, torch.full((6, 3, 3), 1 / 3))


def test_heading_scale_wraps_into_range():
    actor = Actor(1, 2, (4,), max_speed=20.0, heading_scale=2.0)
    a = torch.tensor([[[-1.0, -0.75, 0.0], [1.0, 0.25, 0.0], [0.0, 0.5 - 1e-6, 0.0]]])
    env = actor.to_env(a)
    torch.testing.assert_close(env[0, :, 0], torch.tensor([0.0, 20.0, 10.0]))
    torch.testing.assert_close(env[0, :, 1], torch.tensor([0.5 * math.pi, 0.5 * math.pi,
                                                           math.pi]), atol=1e-4, rtol=0)
    assert env[..., 1].abs().max() <= math.pi


def test_speed_maps():
    a = torch.tensor([[[-1.0, 0.0, 0.0], [-0.2, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    affine = Actor(1, 2, (4,), max_speed=20.0).to_env(a)[0, :, 0]
    relu = Actor(1, 2, (4,), max_speed=20.0, speed_map='relu').to_env(a)[0, :, 0]
    torch.testing.assert_close(affine, torch.tensor([0.0, 8.0, 15.0, 20.0]))
    torch.testing.assert_close(relu, torch.tensor([0.0, 0.0, 10.0, 20.0]))
    with pytest.raises(ValueError, match='speed_map'):
        Actor(1, 2, (4,), max_speed=20.0, speed_map='cubic')

