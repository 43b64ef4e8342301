"""The deployed actor in numpy: policy files in, deterministic actions out, no torch anywhere.

``uav-wet evaluate`` (through :func:`uav_wet.act.policy_files.load_policy`) and the ROS 2 agent
node both run :class:`NumpyActor`, the one implementation of deployed inference, so a lockstep
episode over ROS 2 equals the in-process one bit for bit; an agent process starts without torch
(about 1 s of CPU less per process at start-up).

This module is also the single source of the two pieces of arithmetic that training shares:
:func:`features` (raw local state -> actor input) and :func:`env_action` (normalised action ->
environment action) are written once against an array namespace ``xp``, numpy here and ``torch``
in :mod:`uav_wet.marl.networks` (``actor_input``, ``Actor.to_env``), which calls them with
``xp=torch``. Only the primitives (tanh, log1p, remainder, the matrix products) then differ
between the two, by float32 rounding; tests/test_marl_inference.py holds them to 1e-6.

The network is the stacked ``Actor_L`` of :mod:`uav_wet.marl.networks`: layer j has weights
``net.layers.<j>.weight`` (U, in, out) and biases ``net.layers.<j>.bias`` (U, 1, out), ReLU
between layers, 6 outputs [mean (3), log std (3)] of which the deterministic action uses
tanh(mean).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
import math
import re
from typing import Any

import numpy as np

from uav_wet.errors import UserError
from uav_wet.sim.model import ObsLayout

OBS_MODES = ('device_xy', 'paper')
SPEED_MAPS = ('affine', 'relu', 'cartesian')
ACTION_DIM = 3  # [speed, heading, wet_raw]
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0  # clamp of the Gaussian's log std (CleanRL's SAC bounds)

_LAYER = re.compile(r'net\.layers\.(\d+)\.(weight|bias)$')


# -- actor input --------------------------------------------------------------------------------
@dataclass(frozen=True)
class ObsConfig:
    """How a raw local state (and the device positions) becomes the networks' input features.

    The scales are the scenario's own constants, recorded in the policy file so that an actor
    normalises exactly as in training.
    """

    mode: str  # 'device_xy' (default: s_u plus relative device positions) or 'paper' (s_u only)
    n_uavs: int  # U
    n_devices: int  # I
    area: tuple[float, float]  # [W, L] m
    n_slots: int  # T, scales the HoE
    device_threshold: float  # B^thr mW*s, scales device batteries
    uav_battery_min: float  # B_u^min W*s
    uav_battery_max: float  # B_u^max W*s
    near_scale: float = 10.0  # m; tanh(dx / near_scale) resolves the last metres to a device

    def __post_init__(self) -> None:
        if self.mode not in OBS_MODES:
            raise ValueError(f'obs_mode {self.mode!r} is not allowed; allowed: '
                             f'{", ".join(OBS_MODES)}')

    @classmethod
    def from_params(cls, params: Any, mode: str = 'device_xy',
                    near_scale: float = 10.0) -> ObsConfig:
        """The configuration for a :class:`uav_wet.params.Params` scenario."""
        s, e = params.scenario, params.energy
        return cls(mode=mode, n_uavs=s.n_uavs, n_devices=s.n_devices,
                   area=(float(s.area[0]), float(s.area[1])), n_slots=s.n_slots,
                   device_threshold=e.device_threshold, uav_battery_min=e.uav_battery_min,
                   uav_battery_max=e.uav_battery_max, near_scale=near_scale)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ObsConfig:
        d = dict(d)
        d['area'] = tuple(float(v) for v in d['area'])
        return cls(**d)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d['area'] = list(self.area)
        return d

    @property
    def obs_dim(self) -> int:
        """M = 2I + 3, the raw local state's length."""
        return 2 * self.n_devices + 3

    @property
    def dim(self) -> int:
        """Length of one UAV's feature vector: M, plus 4I in ``device_xy`` mode."""
        return self.obs_dim + (4 * self.n_devices if self.mode == 'device_xy' else 0)


def features(obs: Any, device_xy: Any, config: ObsConfig, xp: Any = np) -> Any:
    """Features (n, U, F) float32 from raw local states ``obs`` (n, U, 2I+3) and device positions
    ``device_xy`` (n, I, 2) m (ignored in ``paper`` mode), both float32 arrays of namespace
    ``xp`` (numpy, or torch on any device); any leading shape in place of n works.

    Normalised s_u (each entry of order 1, chosen here, the paper is silent):
      x_u, y_u -> 2 q / [W, L] - 1 in [-1, 1];  H_i -> log(1 + H_i) / log(1 + T) (resolves the
      small HoE values that matter most);  B_i -> B_i / B^thr - 1 (0 at the threshold, > 0 once
      satisfied);  B_u -> (B_u - B_u^min) / (B_u^max - B_u^min) (< 0 below the constraint).
    ``device_xy`` mode then appends, per device i, (q_i - q_u) / [W, L] (where, coarse) and
    tanh((q_i - q_u) / near_scale) (the last metres, where the 6.6 m charging radius lives).
    """
    c = config
    i = c.n_devices
    lay = ObsLayout(i)
    area = xp.asarray(c.area, dtype=xp.float32, device=obs.device)
    xy = obs[..., lay.xy]
    b_u = lay.uav_battery
    parts = [
        2.0 * xy / area - 1.0,
        xp.log1p(xp.clip(obs[..., lay.hoe], 0.0, None)) / math.log1p(c.n_slots),
        obs[..., lay.device_battery] / c.device_threshold - 1.0,
        (obs[..., b_u:b_u + 1] - c.uav_battery_min) / (c.uav_battery_max - c.uav_battery_min),
    ]
    if c.mode == 'device_xy':
        rel = device_xy[..., None, :, :] - xy[..., :, None, :]  # (n, U, I, 2) m
        flat = tuple(rel.shape[:-2]) + (2 * i,)
        parts.append((rel / area).reshape(flat))
        parts.append(xp.tanh(rel / c.near_scale).reshape(flat))
    return xp.concatenate(parts, -1)


def env_action(a: Any, max_speed: float, heading_scale: float = 1.0, speed_map: str = 'affine',
               xp: Any = np) -> Any:
    """Environment action [speed m/s, heading rad, wet_raw] (..., 3) from a normalised one
    ``a`` in [-1, 1]^3 (..., 3), an array of namespace ``xp`` (numpy or torch).

    Heading k pi a_1 for ``heading_scale`` k, wrapped into [-pi, pi) when k != 1; speed
    (a_0 + 1) V_max / 2 (``speed_map`` 'affine') or V_max max(a_0, 0) ('relu'); or, with
    'cartesian', the velocity V_max (a_0, a_1) clipped to norm V_max (heading_scale unused);
    wet_raw = a_2 (WET on iff >= 0). ``Actor.to_env`` of the training code is this function with
    ``xp=torch``; why these maps, see :class:`uav_wet.marl.networks.Actor`.
    """
    if speed_map not in SPEED_MAPS:
        raise ValueError(f'speed_map {speed_map!r} is not allowed; allowed: '
                         f'{", ".join(SPEED_MAPS)}')
    if speed_map == 'cartesian':
        # (a_0, a_1) is the velocity V_max (a_0, a_1), clipped to norm 1: 'fly to the device' is
        # linear in its offset (offset / (V_max theta)) and hover is the centre of the box.
        norm = xp.sqrt(a[..., 0] * a[..., 0] + a[..., 1] * a[..., 1])
        speed = xp.clip(norm, 0.0, 1.0) * max_speed
        return xp.stack([speed, xp.arctan2(a[..., 1], a[..., 0]), a[..., 2]], -1)
    heading = a[..., 1] * (math.pi * heading_scale)
    if heading_scale != 1.0:
        heading = xp.remainder(heading + math.pi, 2.0 * math.pi) - math.pi
    if speed_map == 'affine':
        speed = (a[..., 0] + 1.0) * (0.5 * max_speed)
    else:
        speed = xp.clip(a[..., 0], 0.0, None) * max_speed
    return xp.stack([speed, heading, a[..., 2]], -1)


def normalised_action(env: np.ndarray, max_speed: float, heading_scale: float = 1.0,
                      speed_map: str = 'affine') -> np.ndarray:
    """A normalised action in [-1, 1]^3 that :func:`env_action` maps onto the environment action
    ``env`` (..., 3) [speed, heading, wet_raw] (numpy): what the controller stores for an action
    it saw a world apply (distributed training), so that a replayed transition means what
    happened.

    Exact (up to rounding) for 'affine' and, within the action box, 'relu' (speed 0 -> a_0 = 0)
    and for 'cartesian' (a_0, a_1) = (speed / V_max)(cos, sin) heading. Where several normalised
    actions give the same environment action (a 'cartesian' output outside the unit disc, which
    env_action clips; a 'relu' a_0 < 0; heading_scale != 1) it returns the one inside the disc /
    with a_0 = 0 / with |a_1| <= 1 / heading_scale.
    """
    if speed_map not in SPEED_MAPS:
        raise ValueError(f'speed_map {speed_map!r} is not allowed; allowed: '
                         f'{", ".join(SPEED_MAPS)}')
    env = np.asarray(env, dtype=np.float64)
    speed = np.clip(env[..., 0] / max_speed, 0.0, 1.0)
    heading = env[..., 1]
    if speed_map == 'cartesian':
        a0, a1 = speed * np.cos(heading), speed * np.sin(heading)
    else:
        wrapped = np.remainder(heading + math.pi, 2.0 * math.pi) - math.pi
        wrapped = np.where(heading == math.pi, math.pi, wrapped)  # keep +pi as +pi
        a1 = wrapped / (math.pi * heading_scale)
        a0 = 2.0 * speed - 1.0 if speed_map == 'affine' else speed
    return np.clip(np.stack([a0, a1, env[..., 2]], -1), -1.0, 1.0)


# -- the actor ----------------------------------------------------------------------------------
class NumpyActor:
    """The stacked deterministic ``Actor_L`` of a policy file: actions tanh(mean), mapped by
    :func:`env_action`, for all UAVs of n environments (:meth:`act`) or one UAV (:meth:`act_one`).

    Float32 throughout, as trained. For n = 1, :meth:`act_one` (k, ...) is bit for bit row k of
    :meth:`act`: both multiply a (1, 1, F) row by the same (1, F, out) slice of the stacked
    weights with the same numpy call (the ROS agent's decision and ``uav-wet evaluate`` of one
    episode are then the same numbers).
    """

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray]], obs_config: ObsConfig,
                 max_speed: float, heading_scale: float = 1.0, speed_map: str = 'affine',
                 config: dict[str, Any] | None = None):
        """``layers``: (weight (U, in, out), bias (U, 1, out)) float32 per linear layer."""
        if speed_map not in SPEED_MAPS:
            raise ValueError(f'speed_map {speed_map!r} is not allowed; allowed: '
                             f'{", ".join(SPEED_MAPS)}')
        self.layers = [(np.ascontiguousarray(w, np.float32), np.ascontiguousarray(b, np.float32))
                       for w, b in layers]
        self.obs_config = obs_config
        self.max_speed = float(max_speed)
        self.heading_scale = float(heading_scale)
        self.speed_map = speed_map
        self.config = config if config is not None else {}
        self.n_uavs = self.layers[0][0].shape[0]

    @classmethod
    def from_arrays(cls, config: dict[str, Any], arrays: dict[str, np.ndarray],
                    where: str = 'policy') -> NumpyActor:
        """The actor of a policy config and its state_dict arrays (see :func:`read_policy`);
        weights that do not fit the config are a :class:`UserError` naming ``where``."""
        try:
            a = config['actor']
            obs_config = ObsConfig.from_dict(config['obs'])
            sizes = (int(a['in_features']), *(int(h) for h in a['hidden']), 2 * ACTION_DIM)
            n = int(a['n_agents'])
            max_speed = float(a['max_speed'])
            heading_scale = float(a.get('heading_scale', 1.0))
            speed_map = str(a.get('speed_map', 'affine'))
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f'policy {where!r}: bad or incomplete config ({exc})') from None
        expected = {f'net.layers.{j}.{kind}': shape
                    for j, (d_in, d_out) in enumerate(zip(sizes, sizes[1:]))
                    for kind, shape in (('weight', (n, d_in, d_out)), ('bias', (n, 1, d_out)))}
        problems = [f'missing {k}' for k in expected if k not in arrays]
        problems += [f'unexpected {k}' for k in arrays if k not in expected]
        problems += [f'{k} has shape {tuple(arrays[k].shape)}, config says {shape}'
                     for k, shape in expected.items()
                     if k in arrays and tuple(arrays[k].shape) != shape]
        if obs_config.dim != sizes[0]:
            problems.append(f'in_features {sizes[0]} but obs mode {obs_config.mode!r} gives '
                            f'{obs_config.dim} features')
        if n != obs_config.n_uavs:
            problems.append(f'{n} actors for {obs_config.n_uavs} UAVs')
        if problems:
            raise UserError(f'policy {where!r}: weights do not match its config: '
                            f'{"; ".join(problems)}')
        layers = [(arrays[f'net.layers.{j}.weight'], arrays[f'net.layers.{j}.bias'])
                  for j in range(len(sizes) - 1)]
        try:
            return cls(layers, obs_config, max_speed, heading_scale, speed_map, config)
        except ValueError as exc:
            raise UserError(f'policy {where!r}: {exc}') from None

    def _forward(self, x: np.ndarray, members: slice | None = None) -> np.ndarray:
        """The network's 6 outputs [mean, log std] (u, B, 6) for agent-first features ``x``."""
        sl = slice(None) if members is None else members
        last = len(self.layers) - 1
        for j, (w, b) in enumerate(self.layers):
            x = np.matmul(x, w[sl])
            x += b[sl]
            if j < last:
                np.maximum(x, 0.0, out=x)
        return x

    def deterministic(self, x: np.ndarray, members: slice | None = None) -> np.ndarray:
        """Normalised actions tanh(mean) (u, B, 3) for agent-first features ``x`` (u, B, F) of
        the UAVs ``members`` (all U by default), each with its own weights."""
        return np.tanh(self._forward(x, members)[..., :ACTION_DIM])

    def sample_one(self, k: int, obs_u: np.ndarray, device_xy: np.ndarray,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """UAV ``k``'s exploring action, as ``Actor.sample`` of training draws it:
        a = tanh(mean + std * noise) with the log std clamped to [LOG_STD_MIN, LOG_STD_MAX] and
        standard normal noise from ``rng``. Returns ``(env action (3,) float64, a (3,))``."""
        if not 0 <= k < self.n_uavs:
            raise ValueError(f'UAV index {k} out of range for a {self.n_uavs}-UAV policy')
        x = features(np.asarray(obs_u, np.float32)[None, None],
                     np.asarray(device_xy, np.float32)[None], self.obs_config)
        out = self._forward(x.transpose(1, 0, 2), slice(k, k + 1))[0, 0].astype(np.float64)
        mean, log_std = out[:ACTION_DIM], np.clip(out[ACTION_DIM:], LOG_STD_MIN, LOG_STD_MAX)
        a = np.tanh(mean + np.exp(log_std) * rng.standard_normal(ACTION_DIM))
        return self.to_env(a).astype(np.float64), a

    def to_env(self, a: np.ndarray) -> np.ndarray:
        """Environment actions from normalised ones (..., 3) (:func:`env_action`)."""
        return env_action(a, self.max_speed, self.heading_scale, self.speed_map)

    def act(self, obs: np.ndarray, device_xy: np.ndarray) -> np.ndarray:
        """Deterministic actions (n, U, 3) float64 for raw local states ``obs`` (n, U, 2I+3) and
        device positions ``device_xy`` (n, I, 2) m of n environments."""
        x = features(np.asarray(obs, np.float32), np.asarray(device_xy, np.float32),
                     self.obs_config)
        a = self.deterministic(x.transpose(1, 0, 2))
        return self.to_env(a).transpose(1, 0, 2).astype(np.float64)

    def act_one(self, k: int, obs_u: np.ndarray, device_xy: np.ndarray) -> np.ndarray:
        """UAV ``k``'s deterministic action [speed m/s, heading rad, wet_raw] (3,) float64 from
        its own raw local state ``obs_u`` (2I+3,) and the device positions ``device_xy`` (I, 2) m;
        the same bits as ``act(...)[0, k]`` for one environment."""
        if not 0 <= k < self.n_uavs:
            raise ValueError(f'UAV index {k} out of range for a {self.n_uavs}-UAV policy')
        x = features(np.asarray(obs_u, np.float32)[None, None],
                     np.asarray(device_xy, np.float32)[None], self.obs_config)
        a = self.deterministic(x.transpose(1, 0, 2), slice(k, k + 1))
        return self.to_env(a)[0, 0].astype(np.float64)


__all__ = ['ACTION_DIM', 'NumpyActor', 'OBS_MODES', 'ObsConfig', 'SPEED_MAPS', 'env_action',
           'features', 'normalised_action']
