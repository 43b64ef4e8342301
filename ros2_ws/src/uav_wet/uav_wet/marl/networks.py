"""MAGRL's neural networks (paper Sec. IV-A), with the U agents' networks stacked.

Local networks (one set per UAV, Fig. 2 left): the actor ``Actor_L``, the twin Q-networks
``Q_L0`` / ``Q_L1``, the V-network ``V_L0`` and its slowly tracking copy ``V_L1``, and a learned
temperature per UAV. The U agents' weights are stacked into tensors (U, in, out) and applied with
one ``torch.baddbmm`` per layer, so a U-agent forward costs about one agent's kernel launches;
agent-first activations (U, B, features) flow through them.

Global networks of the central controller (Fig. 2 right): a self-attention block over the U UAV
tokens weighted by the similarity matrix Z, eq. (13), followed by 2 fully connected layers, for
``Q_G`` (tokens carry each UAV's action too), ``V_G0`` and ``V_G1``.

Deployed actors (``uav-wet evaluate``, the ROS 2 agent node) run without torch, in
:mod:`uav_wet.act.mlp_actor`, which also defines :class:`ObsConfig`, the feature building
(:func:`actor_input` here is that function on torch tensors) and the action map
(:meth:`Actor.to_env` likewise); this module is for training.

Actor input (a documented deviation, docs/model.md "Learning choices"): the paper's local state
s_u = [x_u, y_u, H_1..H_I, B_1..B_I, B_u] holds no device positions, yet device positions are drawn
anew every episode, and a UAV must come within about 6.6 m of a device to charge it at all
(docs/model.md, preset A); an actor that cannot see where the devices are cannot fly to them. So
the
default ``obs_mode='device_xy'`` appends the devices' positions relative to the UAV to the
normalised s_u; ``obs_mode='paper'`` is the normalised s_u alone. The published ROS observation
stays s_u; the agent node receives the device positions separately and builds the same features.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import nn

from uav_wet.act.mlp_actor import (
    ACTION_DIM,
    env_action,
    features,
    LOG_STD_MAX,
    LOG_STD_MIN,
    OBS_MODES,
    ObsConfig,
    SPEED_MAPS,
)


# -- actor input --------------------------------------------------------------------------------
def actor_input(obs: np.ndarray | torch.Tensor, device_xy: np.ndarray | torch.Tensor,
                config: ObsConfig, device: torch.device | str | None = None) -> torch.Tensor:
    """Features (n, U, F) float32 on ``device`` from raw local states ``obs`` (n, U, 2I+3) and
    device positions ``device_xy`` (n, I, 2) m: :func:`uav_wet.act.mlp_actor.features` (the
    one definition, shared with the deployed numpy actor) on torch tensors."""
    obs_t = torch.as_tensor(obs, dtype=torch.float32, device=device)
    dev = torch.as_tensor(device_xy, dtype=torch.float32, device=obs_t.device)
    return features(obs_t, dev, config, torch)


# -- batched building blocks --------------------------------------------------------------------
class BatchedLinear(nn.Module):
    """``n`` independent linear layers applied at once: (n, B, in) -> (n, B, out).

    Weights (n, in, out), biases (n, 1, out), each member initialised like ``nn.Linear``.
    ``detached=True`` uses the weights without recording a gradient for them, so a loss (the
    actor's) can differentiate through a critic without training it.
    """

    def __init__(self, n: int, in_features: int, out_features: int):
        super().__init__()
        bound = 1.0 / math.sqrt(in_features)
        self.weight = nn.Parameter(torch.empty(n, in_features, out_features).uniform_(-bound,
                                                                                      bound))
        self.bias = nn.Parameter(torch.empty(n, 1, out_features).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor, detached: bool = False) -> torch.Tensor:
        w, b = (self.weight.detach(), self.bias.detach()) if detached else \
            (self.weight, self.bias)
        return torch.baddbmm(b, x, w)

    def member(self, k: int, x: torch.Tensor) -> torch.Tensor:
        """Member ``k`` alone on ``x`` (B, in) -> (B, out)."""
        return torch.addmm(self.bias[k, 0], x, self.weight[k])


class BatchedMLP(nn.Module):
    """``n`` independent ReLU MLPs ``in -> hidden... -> out`` as stacked layers."""

    def __init__(self, n: int, in_features: int, hidden: tuple[int, ...], out_features: int):
        super().__init__()
        sizes = (in_features, *hidden, out_features)
        self.layers = nn.ModuleList(BatchedLinear(n, a, b) for a, b in zip(sizes, sizes[1:]))

    def forward(self, x: torch.Tensor, detached: bool = False) -> torch.Tensor:
        last = len(self.layers) - 1
        for j, layer in enumerate(self.layers):
            x = layer(x, detached)
            if j < last:
                x = torch.relu(x)
        return x

    def member(self, k: int, x: torch.Tensor) -> torch.Tensor:
        last = len(self.layers) - 1
        for j, layer in enumerate(self.layers):
            x = layer.member(k, x)
            if j < last:
                x = torch.relu(x)
        return x


def hidden_sizes(width: int, depth: int) -> tuple[int, ...]:
    """Hidden layer sizes of a local network with ``depth`` linear layers in all.

    The paper's "4 layers, 256 neurons in the hidden layer" is read as 4 linear layers: 3 hidden
    layers of 256 and the output layer.
    """
    if depth < 1 or width < 1:
        raise ValueError(f'network depth {depth} and width {width} must be >= 1')
    return (width,) * (depth - 1)


# -- local networks -----------------------------------------------------------------------------
class Actor(nn.Module):
    """``Actor_L`` of every UAV: a tanh-squashed Gaussian over [speed, heading, wet_raw].

    Works in the normalised action space [-1, 1]^3 (what the critics see and the replay buffer
    stores); :meth:`to_env` maps it to [0, V_max] m/s, [-pi, pi] rad and [-1, 1] (WET iff >= 0).

    ``heading_scale`` k maps the heading output to k pi a, wrapped into [-pi, pi]. k = 1 is the
    plain map; with k = 1 every heading near west (+-pi) needs a saturated tanh, which a squashed
    Gaussian reaches only slowly, while k = 2 puts every direction inside (-1, 1) (west at
    +-0.5), at the cost of a critic that is periodic in that output. ``speed_map`` 'affine'
    maps [-1, 1] onto [0, V_max]; 'relu' maps a to V_max max(a, 0), so that hovering (the only
    way to charge a device for several slots) is half of the action range instead of its
    saturated edge.
    """

    def __init__(self, n_agents: int, in_features: int, hidden: tuple[int, ...],
                 max_speed: float, heading_scale: float = 1.0, speed_map: str = 'affine'):
        super().__init__()
        if speed_map not in SPEED_MAPS:
            raise ValueError(f'speed_map {speed_map!r} is not allowed; allowed: '
                             f'{", ".join(SPEED_MAPS)}')
        self.n_agents = n_agents
        self.in_features = in_features
        self.hidden = tuple(hidden)
        self.max_speed = float(max_speed)
        self.heading_scale = float(heading_scale)
        self.speed_map = speed_map
        self.net = BatchedMLP(n_agents, in_features, self.hidden, 2 * ACTION_DIM)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and log std (U, B, 3) of the pre-squash Gaussian for features (U, B, F)."""
        mean, log_std = self.net(x).chunk(2, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised sample a = tanh(mean + std * noise) (U, B, 3) and log pi(a) (U, B).

        The log-density includes the tanh change of variables (Haarnoja et al. 2018, App. C),
        in the numerically stable form log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)).
        """
        mean, log_std = self(x)
        std = log_std.exp()
        noise = torch.randn_like(mean)
        u = mean + std * noise
        a = torch.tanh(u)
        log_prob = (-0.5 * noise.pow(2) - log_std - 0.5 * math.log(2.0 * math.pi)).sum(-1)
        log_prob = log_prob - (2.0 * (math.log(2.0) - u - nn.functional.softplus(-2.0 * u))
                               ).sum(-1)
        return a, log_prob

    def deterministic(self, x: torch.Tensor) -> torch.Tensor:
        """The deterministic action tanh(mean), (U, B, 3)."""
        return torch.tanh(self(x)[0])

    def to_env(self, a: torch.Tensor) -> torch.Tensor:
        """Environment action [speed m/s, heading rad, wet_raw] from a normalised one (..., 3):
        :func:`uav_wet.act.mlp_actor.env_action` (shared with the deployed numpy actor) on
        torch tensors, differentiable where the maps are."""
        return env_action(a, self.max_speed, self.heading_scale, self.speed_map, torch)

    def config(self) -> dict[str, Any]:
        """Constructor arguments (JSON-able), as a policy file records them."""
        return {'n_agents': self.n_agents, 'in_features': self.in_features,
                'hidden': list(self.hidden), 'max_speed': self.max_speed,
                'heading_scale': self.heading_scale, 'speed_map': self.speed_map}


class TwinQ(nn.Module):
    """``Q_L0`` and ``Q_L1`` of every UAV as one stack of 2U MLPs on [features, action]."""

    def __init__(self, n_agents: int, in_features: int, hidden: tuple[int, ...]):
        super().__init__()
        self.n_agents = n_agents
        self.net = BatchedMLP(2 * n_agents, in_features + ACTION_DIM, hidden, 1)

    def forward(self, x: torch.Tensor, a: torch.Tensor, detached: bool = False) -> torch.Tensor:
        """Q-values (2, U, B) for features (U, B, F) and normalised actions (U, B, 3)."""
        xa = torch.cat([x, a], dim=-1)
        q = self.net(torch.cat([xa, xa], dim=0), detached)
        return q.view(2, self.n_agents, -1)


class VNet(nn.Module):
    """``V_L0`` (or its target ``V_L1``) of every UAV: (U, B, F) -> (U, B)."""

    def __init__(self, n_agents: int, in_features: int, hidden: tuple[int, ...]):
        super().__init__()
        self.net = BatchedMLP(n_agents, in_features, hidden, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).squeeze(-1)


# -- global networks ----------------------------------------------------------------------------
class ZAttention(nn.Module):
    """The self-attention block of eq. (13) over the U UAV tokens of each sample.

    W_att = row-softmax((1/sqrt(M)) (o W_q)(o W_k)^T (element-wise) Z), W_v' = o W_v,
    o~ = W_att W_v' + W_v'. The product with Z is element-wise, so a UAV far from every other
    (its row of Z is about 0) gets uniform attention weights 1/U over all UAVs, itself included.
    ``scale_dim`` is the M of eq. (13), the length of a UAV's state features.
    """

    def __init__(self, in_features: int, att_dim: int, scale_dim: int):
        super().__init__()
        self.w_q = nn.Linear(in_features, att_dim, bias=False)
        self.w_k = nn.Linear(in_features, att_dim, bias=False)
        self.w_v = nn.Linear(in_features, att_dim, bias=False)
        self.scale = 1.0 / math.sqrt(scale_dim)

    def weights(self, o: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """W_att (B, U, U) for tokens ``o`` (B, U, d) and similarity ``z`` (B, U, U)."""
        logits = torch.matmul(self.w_q(o), self.w_k(o).transpose(-1, -2)) * self.scale
        return torch.softmax(logits * z, dim=-1)

    def forward(self, o: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Global feature matrix o~ (B, U, att_dim)."""
        v = self.w_v(o)
        return torch.matmul(self.weights(o, z), v) + v


class GlobalCritic(nn.Module):
    """``Q_G`` (``with_action=True``) or ``V_G0`` / ``V_G1``: attention, then 2 FC layers.

    Tokens are each UAV's features (and, for Q_G, its normalised action); the U rows of o~ are
    flattened into the first FC layer, so the value is a team value for the whole graph.
    """

    def __init__(self, n_agents: int, in_features: int, att_dim: int, hidden: int,
                 with_action: bool):
        super().__init__()
        self.with_action = with_action
        token = in_features + (ACTION_DIM if with_action else 0)
        self.attention = ZAttention(token, att_dim, in_features)
        self.fc1 = nn.Linear(n_agents * att_dim, hidden)
        self.fc2 = nn.Linear(hidden, 1)

    def forward(self, x: torch.Tensor, z: torch.Tensor,
                a: torch.Tensor | None = None) -> torch.Tensor:
        """Value (B,) for features ``x`` (B, U, F), similarity ``z`` (B, U, U) and, for Q_G,
        normalised actions ``a`` (B, U, 3)."""
        tokens = torch.cat([x, a], dim=-1) if self.with_action else x
        h = self.attention(tokens, z).flatten(1)
        return self.fc2(torch.relu(self.fc1(h))).squeeze(-1)


__all__ = ['ACTION_DIM', 'Actor', 'BatchedLinear', 'BatchedMLP', 'GlobalCritic', 'OBS_MODES',
           'ObsConfig', 'SPEED_MAPS', 'TwinQ', 'VNet', 'ZAttention', 'actor_input', 'hidden_sizes']
