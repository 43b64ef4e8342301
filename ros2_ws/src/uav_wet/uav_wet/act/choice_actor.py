"""The device-choice actor (``actor: choice``): each UAV chooses a device (or to loiter) and WET
on/off, then flies by the option of :mod:`uav_wet.act.options`. A documented deviation from the
paper, whose ``Actor_L`` regresses [V, phi, C] from s_u (``actor: mlp``, still the default of
``recipes/paper.yaml``).

Why (docs/learning.md): an MLP over concatenated device features averages between candidate
devices and misses the 6.6 m charging disc by tens of metres; here precision comes from the
geometry (the option flies exactly to the chosen device) and the network only scores devices.

**Input** of UAV u, from what a deployed UAV receives: its local state s_u (x_u, y_u, every H_i
and B_i, B_u), the device positions, the other UAVs' positions (published by the world on the
ROS graph) and the slot index t. Per device i a token (:func:`choice_features`): distance and
direction to it in slots of flight, whether it is in charging range, its deficit in slots of
charging, HoE, how far the nearest other UAV is from it and how many other UAVs are nearer than
u, and the nearest other unsatisfied device; per UAV a context (position, battery, time left,
share of unsatisfied devices). Every length is in units of one slot of flight V_max theta and
every energy in slots of charging, so one network serves any number of devices and, trained
over team sizes (``scenario_sizes``), of UAVs.

**Network** (:func:`forward`, the same arithmetic in numpy for deployment and in torch for
training, as :func:`uav_wet.act.mlp_actor.features`): a shared MLP embeds each device token, the
context is added, one self-attention layer lets the devices see each other, and a head scores
each device with WET off/on; a loiter head scores the loiter target from the context and the
mean device embedding. Output: 2 (I + 1) logits in option order o = 2 j + c. The weights are
shared by all UAVs (the paper trains one actor per UAV; with set inputs one network serves every
UAV and any U). The deterministic action is the best option; training samples from
softmax(logits) (discrete SAC).

The critics of training (:mod:`uav_wet.marl.choice_learner`) use the same network shape with
per-option Q-values instead of logits.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
import math
from typing import Any

import numpy as np

from uav_wet.act.options import (
    option_env_action,
    OptionSpace,
)
from uav_wet.errors import UserError
from uav_wet.sim.model import ObsLayout
from uav_wet.sim.slots import SlotFacts

DEVICE_FEATURES = 19
CONTEXT_FEATURES = 8
# independent: every UAV takes its best option (decentralised, as the paper's actors decide);
# matching: the team's scores are decoded jointly, best first, a device going to one UAV only
# (every agent computes the same decoding from team_state, so execution stays decentralised).
DECODES = ('independent', 'matching')


@dataclass(frozen=True)
class ChoiceConfig:
    """The scenario constants the features and options use (recorded in policy files)."""

    n_uavs: int  # U
    area: tuple[float, float]  # [W, L] m
    n_slots: int  # T
    device_threshold: float  # B^thr mW*s
    uav_battery_min: float  # B_u^min W*s
    uav_battery_max: float  # B_u^max W*s
    charge_per_slot: float  # e1 mW*s, one UAV overhead for one slot
    charging_radius: float  # m, one UAV
    options: OptionSpace
    decode: str = 'independent'  # how the team's options follow from the scores (DECODES)

    @classmethod
    def from_params(cls, params: Any) -> ChoiceConfig:
        s, e = params.scenario, params.energy
        facts = SlotFacts.of(params)
        return cls(n_uavs=s.n_uavs, area=(float(s.area[0]), float(s.area[1])),
                   n_slots=s.n_slots, device_threshold=e.device_threshold,
                   uav_battery_min=e.uav_battery_min, uav_battery_max=e.uav_battery_max,
                   charge_per_slot=facts.charge_per_slot,
                   charging_radius=facts.charging_radius,
                   options=OptionSpace.from_params(params, facts))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ChoiceConfig:
        d = dict(d)
        d['area'] = tuple(float(v) for v in d['area'])
        d['options'] = OptionSpace.from_dict(d['options'])
        return cls(**d)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d['area'] = list(self.area)
        d['options'] = self.options.to_dict()
        return d

    @property
    def flight(self) -> float:
        """V_max theta: the length unit of the features, m."""
        return self.options.max_speed * self.options.slot_length


# -- features -------------------------------------------------------------------------------------
def choice_features(obs: np.ndarray, device_xy: np.ndarray, t: np.ndarray,
                    cfg: ChoiceConfig) -> tuple[np.ndarray, np.ndarray]:
    """Device tokens (n, U, I, 19) and contexts (n, U, 8) float32 from the joint raw local states
    ``obs`` (n, U, 2I+3) (each UAV's s_u; the other UAVs' positions come from their rows),
    ``device_xy`` (n, I, 2) m and the slot index ``t`` (n,)."""
    obs = np.asarray(obs, dtype=np.float64)
    dev = np.asarray(device_xy, dtype=np.float64)
    n, u, _ = obs.shape
    lay = ObsLayout.of(obs)
    i = lay.n_devices
    r = cfg.flight
    area = np.asarray(cfg.area)
    xy = obs[..., lay.xy]  # (n, U, 2)
    hoe = obs[:, 0, lay.hoe]  # (n, I), the same in every UAV's s_u
    bat = obs[:, 0, lay.device_battery]
    b_u = obs[..., lay.uav_battery]
    t = np.asarray(t, dtype=np.float64).reshape(n)
    thr = cfg.device_threshold
    unsat = bat < thr
    deficit = np.maximum(thr - bat, 0.0)

    rel = dev[:, None, :, :] - xy[:, :, None, :]  # (n, U, I, 2)
    d = np.hypot(rel[..., 0], rel[..., 1])  # (n, U, I)
    dr = d / r
    # The other UAVs: the nearest one's distance to each device, and how many are nearer than u
    # (equal distances: the lower index counts as nearer, so that ranks are distinct).
    idx = np.arange(u)
    d_u, d_v = d[:, :, None, :], d[:, None, :, :]  # (n, u, v, I)
    nearer = (d_v < d_u) | ((d_v == d_u) & (idx[None, :] < idx[:, None])[None, :, :, None])
    nearer[:, idx, idx, :] = False  # v nearer than u
    n_nearer = nearer.sum(axis=2)
    d_other = np.where(np.eye(u, dtype=bool)[None, :, :, None], np.inf,
                       np.broadcast_to(d[:, None, :, :], (n, u, u, i))).min(axis=2) \
        if u > 1 else np.full_like(d, np.inf)
    d_other = np.where(np.isfinite(d_other), d_other, 10.0 * r)
    # The nearest other unsatisfied device of each device.
    dd = np.hypot(*(dev[:, :, None, :] - dev[:, None, :, :]).transpose(3, 0, 1, 2))
    dd = np.where(np.eye(i, dtype=bool)[None] | ~unsat[:, None, :], np.inf, dd)
    nn = dd.min(axis=2) if i > 1 else np.full((n, i), np.inf)
    nn = np.where(np.isfinite(nn), nn, 10.0 * r)

    def per_dev(x: np.ndarray) -> np.ndarray:
        return np.broadcast_to(x[:, None, :], (n, u, i))

    tok = np.stack([
        np.log1p(dr),
        np.minimum(np.ceil(dr - 1e-9), 20.0) / 10.0,
        rel[..., 0] / area[0],
        rel[..., 1] / area[1],
        rel[..., 0] / np.maximum(d, 1e-9) * (d > 1e-9),
        rel[..., 1] / np.maximum(d, 1e-9) * (d > 1e-9),
        np.tanh(d / max(cfg.charging_radius, 1e-3)),
        (d <= cfg.charging_radius).astype(np.float64),
        per_dev(deficit / thr),
        per_dev(np.ceil(deficit / cfg.charge_per_slot - 1e-9) / 4.0),
        per_dev(unsat.astype(np.float64)),
        per_dev(np.log1p(np.maximum(hoe, 0.0)) / math.log1p(cfg.n_slots)),
        np.log1p(d_other / r),
        np.minimum(np.ceil(d_other / r - 1e-9), 20.0) / 10.0,
        n_nearer / max(u - 1, 1),
        (n_nearer == 0).astype(np.float64),
        per_dev(np.log1p(nn / r)),
        per_dev(2.0 * dev[..., 0] / area[0] - 1.0),
        per_dev(2.0 * dev[..., 1] / area[1] - 1.0),
    ], axis=-1)
    # Context of each UAV.
    dxy = xy[:, :, None, :] - xy[:, None, :, :]
    duv = np.hypot(dxy[..., 0], dxy[..., 1])
    duv[:, idx, idx] = np.inf
    near_uav = duv.min(axis=2) if u > 1 else np.full((n, u), np.inf)
    near_uav = np.where(np.isfinite(near_uav), near_uav, 10.0 * r)
    left = np.maximum(cfg.n_slots - t, 0.0)
    ctx = np.stack([
        2.0 * xy[..., 0] / area[0] - 1.0,
        2.0 * xy[..., 1] / area[1] - 1.0,
        (b_u - cfg.uav_battery_min) / (cfg.uav_battery_max - cfg.uav_battery_min),
        np.broadcast_to((t / cfg.n_slots)[:, None], (n, u)),
        np.broadcast_to((np.log1p(left) / math.log1p(cfg.n_slots))[:, None], (n, u)),
        np.broadcast_to(unsat.mean(axis=1)[:, None], (n, u)) if i else np.zeros((n, u)),
        np.broadcast_to((unsat.sum(axis=1) / 8.0)[:, None], (n, u)),
        np.log1p(near_uav / r),
    ], axis=-1)
    return tok.astype(np.float32), ctx.astype(np.float32)


# -- the network, in numpy or torch ---------------------------------------------------------------
def network_shapes(hidden: int, out_per_token: int,
                   norm: bool = False) -> dict[str, tuple[int, ...]]:
    """Parameter names and shapes of one choice network (actor: 2 outputs per token);
    ``norm`` adds LayerNorms after the device embedding and in the heads (RLPD's critics)."""
    h = hidden
    extra = {'ln0.g': (h,), 'ln0.b': (h,), 'ln2.g': (h,), 'ln2.b': (h,)} if norm else {}
    return {**extra,
        'dev1.w': (DEVICE_FEATURES, h), 'dev1.b': (h,),
        'dev2.w': (h, h), 'dev2.b': (h,),
        'ctx.w': (CONTEXT_FEATURES, h), 'ctx.b': (h,),
        'att.q': (h, h), 'att.k': (h, h), 'att.v': (h, h), 'att.o': (h, h),
        'ln1.g': (h,), 'ln1.b': (h,),
        'head1.w': (h, h), 'head1.b': (h,),
        'head2.w': (h, out_per_token), 'head2.b': (out_per_token,),
        'loit1.w': (2 * h, h), 'loit1.b': (h,),
        'loit2.w': (h, out_per_token), 'loit2.b': (out_per_token,),
    }


def _relu(x: Any, xp: Any) -> Any:
    return np.maximum(x, 0.0) if xp is np else xp.relu(x)


def _layer_norm(x: Any, g: Any, b: Any, xp: Any) -> Any:
    """LayerNorm over the last axis (biased variance, eps 1e-5, as torch's)."""
    if xp is np:
        mu = x.mean(axis=-1, keepdims=True)
        var = ((x - mu) ** 2).mean(axis=-1, keepdims=True)
        return (x - mu) / np.sqrt(var + 1e-5) * g + b
    return xp.nn.functional.layer_norm(x, x.shape[-1:], g, b, 1e-5)


def _softmax(x: Any, xp: Any) -> Any:
    if xp is np:
        z = np.exp(x - x.max(axis=-1, keepdims=True))
        return z / z.sum(axis=-1, keepdims=True)
    return xp.softmax(x, dim=-1)


def _mean_tokens(x: Any, xp: Any) -> Any:
    return x.mean(axis=-2) if xp is np else x.mean(dim=-2)


def forward(w: dict[str, Any], tok: Any, ctx: Any, xp: Any = np) -> tuple[Any, Any]:
    """Per-option outputs (..., 2 (I + 1) / 2 * k) and the pooled embedding (..., hidden) of a
    choice network with weights ``w`` (:func:`network_shapes`) for device tokens ``tok``
    (..., I, 19) and contexts ``ctx`` (..., 8). The outputs of device j come first (k per
    token), the loiter target's last; for the actor k = 2 (WET off, on) and the outputs are the
    option logits in the order o = 2 j + c."""
    norm = 'ln0.g' in w
    e = _relu(tok @ w['dev1.w'] + w['dev1.b'], xp)
    e = e @ w['dev2.w'] + w['dev2.b']
    if norm:
        e = _layer_norm(e, w['ln0.g'], w['ln0.b'], xp)
    c = ctx @ w['ctx.w'] + w['ctx.b']
    h = _relu(e + c[..., None, :], xp)
    # One self-attention layer over the devices (single head), residual, layer norm.
    q, k, v = h @ w['att.q'], h @ w['att.k'], h @ w['att.v']
    kt = k.swapaxes(-1, -2) if xp is np else k.transpose(-1, -2)
    a = _softmax((q @ kt) * (1.0 / math.sqrt(q.shape[-1])), xp)
    h = _layer_norm(h + (a @ v) @ w['att.o'], w['ln1.g'], w['ln1.b'], xp)
    z = h @ w['head1.w'] + w['head1.b']
    if norm:
        z = _layer_norm(z, w['ln2.g'], w['ln2.b'], xp)
    dev_out = _relu(z, xp) @ w['head2.w'] + w['head2.b']
    pooled = _mean_tokens(h, xp)
    both = xp.concatenate([_relu(c, xp), pooled], -1) if xp is np else \
        xp.cat([_relu(c, xp), pooled], dim=-1)
    loit = _relu(both @ w['loit1.w'] + w['loit1.b'], xp) @ w['loit2.w'] + w['loit2.b']
    shape = tuple(dev_out.shape[:-2]) + (-1,)
    if xp is np:
        out = np.concatenate([dev_out.reshape(shape), loit], -1)
    else:
        out = xp.cat([dev_out.reshape(shape), loit], dim=-1)
    return out, pooled


# -- the deployed actor ---------------------------------------------------------------------------
class ChoiceActor:
    """A trained choice actor in numpy (``uav-wet evaluate``, the ROS 2 agent)."""

    def __init__(self, weights: dict[str, np.ndarray], cfg: ChoiceConfig,
                 config: dict[str, Any] | None = None):
        self.w = {k: np.ascontiguousarray(v, np.float32) for k, v in weights.items()}
        self.cfg = cfg
        self.config = config if config is not None else {}
        self.n_uavs = cfg.n_uavs
        self.hidden = self.w['dev1.w'].shape[1]

    @classmethod
    def from_arrays(cls, config: dict[str, Any], arrays: dict[str, np.ndarray],
                    where: str = 'policy') -> ChoiceActor:
        try:
            cfg = ChoiceConfig.from_dict(config['choice'])
            hidden = int(config['actor']['hidden'])
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f'policy {where!r}: bad or incomplete choice-actor config ({exc})') \
                from None
        want = network_shapes(hidden, 2)
        problems = [f'missing {k}' for k in want if k not in arrays]
        problems += [f'unexpected {k}' for k in arrays if k not in want]
        problems += [f'{k} has shape {tuple(arrays[k].shape)}, config says {s}'
                     for k, s in want.items() if k in arrays and tuple(arrays[k].shape) != s]
        if problems:
            raise UserError(f'policy {where!r}: weights do not match its config: '
                            f'{"; ".join(problems)}')
        return cls(arrays, cfg, config)

    def logits(self, obs: np.ndarray, device_xy: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Option logits (n, U, 2 (I + 1)) float32."""
        tok, ctx = choice_features(obs, device_xy, t, self.cfg)
        return forward(self.w, tok, ctx)[0]

    def choose(self, obs: np.ndarray, device_xy: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Every UAV's option (n, U) int: the scores decoded as ``cfg.decode`` says."""
        return decode(self.logits(obs, device_xy, t), self.cfg.decode)

    def act(self, obs: np.ndarray, device_xy: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Deterministic actions (n, U, 3) float64 [speed, heading, wet_raw] of n environments
        (joint raw local states ``obs`` (n, U, 2I+3), devices (n, I, 2), slots ``t`` (n,))."""
        option = self.choose(obs, device_xy, t)
        return option_env_action(option, np.asarray(obs)[..., 0:2], device_xy, self.cfg.options)

    def act_one(self, k: int, obs_u: np.ndarray, team_xy: np.ndarray, device_xy: np.ndarray,
                t: int) -> np.ndarray:
        """UAV ``k``'s deterministic action (3,) from its own s_u ``obs_u`` (2I+3,), the team's
        ``team_xy`` (U, 3) [x, y, B_u] of ``team_state`` ((U, 2) positions suffice for the
        independent decoding), the devices (I, 2) and slot ``t``; the same bits as ``act`` of
        the joint state."""
        obs = team_obs(k, obs_u, team_xy)
        dev = np.asarray(device_xy)[None]
        option = self.choose(obs, dev, np.array([t]))[:, k:k + 1]
        return option_env_action(option, obs[:, k:k + 1, 0:2], dev, self.cfg.options,
                                 np.array([k]), obs.shape[1])[0, 0]

    def sample_one(self, k: int, obs_u: np.ndarray, team_xy: np.ndarray, device_xy: np.ndarray,
                   t: int, rng: np.random.Generator) -> tuple[np.ndarray, int]:
        """UAV ``k``'s exploring action: an option drawn from softmax(logits) with ``rng``.
        Returns ``(env action (3,), option)``."""
        obs = team_obs(k, obs_u, team_xy)
        logit = self.logits(obs, np.asarray(device_xy)[None], np.array([t]))[0, k]
        p = np.exp(logit - logit.max())
        p /= p.sum()
        option = int(rng.choice(len(p), p=p))
        act = option_env_action(np.array([[option]]), obs[:, k:k + 1, 0:2],
                                np.asarray(device_xy)[None], self.cfg.options, np.array([k]),
                                obs.shape[1])
        return act[0, 0], option


def team_obs(k: int, obs_u: np.ndarray, team: np.ndarray) -> np.ndarray:
    """The joint observation (1, U, M) as UAV ``k`` can build it: every row is s_u of UAV k
    with that UAV's position and, when ``team`` (U, 3) holds them, its battery B_v (the rows
    of ``uav-wet evaluate``'s joint state, exactly); with ``team`` (U, 2) positions only (the
    independent decoding reads no other row's battery). Row k is s_u itself."""
    obs_u = np.asarray(obs_u, dtype=np.float64)
    team = np.asarray(team, dtype=np.float64)
    u = team.shape[0]
    lay = ObsLayout.of(obs_u)
    obs = np.repeat(obs_u[None, None, :], u, axis=1)
    obs[0, :, lay.xy] = team[:, 0:2]
    if team.shape[1] >= 3:
        obs[0, :, lay.uav_battery] = team[:, 2]
    obs[0, k] = obs_u
    return obs


def decode(scores: np.ndarray, mode: str = 'independent') -> np.ndarray:
    """Options (n, U) from per-option scores (n, U, 2 (I + 1)) (logits, or logits plus Gumbel
    noise to sample). ``independent``: each UAV's best (first maximum on ties). ``matching``:
    repeatedly the best remaining (UAV, option) pair of the team (ties: lower UAV, then lower
    option), after which that UAV is done and, for a device option, the device is closed to the
    others (both WET choices); loiter is never closed, so every UAV gets an option."""
    if mode not in DECODES:
        raise ValueError(f'decode {mode!r} is not allowed; allowed: {", ".join(DECODES)}')
    if mode == 'independent':
        return np.argmax(scores, axis=-1)
    s = np.array(scores, dtype=np.float64)
    n, u, k = s.shape
    n_dev = k // 2 - 1
    rows = np.arange(n)
    out = np.zeros((n, u), dtype=np.int64)
    for _ in range(u):
        best = np.argmax(s.reshape(n, u * k), axis=1)
        uav, opt = np.divmod(best, k)
        out[rows, uav] = opt
        s[rows, uav, :] = -np.inf
        dev = opt // 2
        closed = dev < n_dev
        r, j = rows[closed], dev[closed]
        s[r, :, 2 * j] = -np.inf
        s[r, :, 2 * j + 1] = -np.inf
    return out


__all__ = ['CONTEXT_FEATURES', 'ChoiceActor', 'ChoiceConfig', 'DECODES', 'DEVICE_FEATURES',
           'choice_features', 'decode', 'forward', 'network_shapes', 'team_obs']
