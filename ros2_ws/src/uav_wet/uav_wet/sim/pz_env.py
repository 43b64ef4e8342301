"""A single-environment PettingZoo ``ParallelEnv`` over :class:`~uav_wet.sim.vec_env.VecEnv`.

Agents are ``uav0 .. uav{U-1}``; each observes its local state s_u (2I+3 raw values) and acts
with ``[speed m/s, heading rad, wet_raw]``. The episode ends by time limit after T slots
(``truncations`` true, ``terminations`` false), after which ``agents`` is empty until ``reset``.
"""
from __future__ import annotations

from typing import Any

from gymnasium import spaces
import numpy as np
from pettingzoo import ParallelEnv

from uav_wet.params import Params
from uav_wet.sim.vec_env import VecEnv


class UavWetParallelEnv(ParallelEnv):
    """PettingZoo parallel API for one environment of the system model (float64)."""

    metadata = {'name': 'uav_wet_v0', 'render_modes': []}

    def __init__(self, params: Params, render_mode: str | None = None):
        if render_mode is not None:
            raise ValueError(f'render_mode {render_mode!r} is not supported; allowed: None')
        self.params = params
        self.render_mode = None
        s, e = params.scenario, params.energy
        self.possible_agents = [f'uav{k}' for k in range(s.n_uavs)]
        self.agents: list[str] = []
        self._env = VecEnv(params, n_envs=1, dtype=np.float64, auto_reset=False)
        i = s.n_devices
        max_hoe = e.initial_hoe + s.n_slots  # H grows by at most 1 per slot (eq. 7)
        low = np.zeros(2 * i + 3)
        high = np.concatenate([[s.area[0], s.area[1]], np.full(i, max_hoe),
                               np.full(i, e.device_battery_max), [e.uav_battery_max]])
        self._obs_space = {a: spaces.Box(low, high, dtype=np.float64)
                           for a in self.possible_agents}
        self._act_space = {a: spaces.Box(np.array([0.0, -np.pi, -1.0]),
                                         np.array([s.max_speed, np.pi, 1.0]), dtype=np.float64)
                           for a in self.possible_agents}
        self._state_space = spaces.Box(np.tile(low, s.n_uavs), np.tile(high, s.n_uavs),
                                       dtype=np.float64)

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_space[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_space[agent]

    @property
    def state_space(self) -> spaces.Box:
        return self._state_space

    def _split(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {a: obs[0, k].copy() for k, a in enumerate(self.possible_agents)}

    def reset(self, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        """Draw a new episode (from ``seed`` when given); ``options`` is unused."""
        obs = self._env.reset(seed=seed)
        self.agents = list(self.possible_agents)
        return self._split(obs), {a: {} for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        """Apply one action per live agent; a missing agent takes the safe action."""
        if not self.agents:
            raise RuntimeError('episode is over: call reset()')
        a = np.zeros((1, len(self.possible_agents), 3))
        a[..., 2] = -1.0  # safe default: hover, WET off
        for k, name in enumerate(self.possible_agents):
            if name in actions:
                a[0, k] = np.asarray(actions[name], dtype=np.float64)
        obs, reward, term, trunc, info = self._env.step(a)
        names = self.agents
        infos = {n: {'harvested': info['harvested'][0].copy(),
                     'h_total': float(info['h_total'][0]),
                     'wet': int(info['wet'][0, k])} for k, n in enumerate(names)}
        out = (self._split(obs), {n: float(reward[0, k]) for k, n in enumerate(names)},
               {n: bool(term[0]) for n in names}, {n: bool(trunc[0]) for n in names}, infos)
        if term[0] or trunc[0]:
            self.agents = []
        return out

    def state(self) -> np.ndarray:
        """Global state: every UAV's local state concatenated, (U * (2I+3),)."""
        return self._env.observation()[0].reshape(-1).copy()

    def close(self) -> None:
        pass
