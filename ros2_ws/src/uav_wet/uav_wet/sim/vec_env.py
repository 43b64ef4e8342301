"""Batched simulator: ``n_envs`` environments stepped together in arrays, with auto-reset."""
from __future__ import annotations

from typing import Any

import numpy as np

from uav_wet.params import Params
from uav_wet.sim import physics as ph
from uav_wet.sim.dynamics import Demand
from uav_wet.sim.model import InitialCondition, Model, sample_initial, State


class VecEnv:
    """``n_envs`` copies of the system model advanced together (environment dimension first).

    ``reset()`` returns observations (n_envs, U, 2I+3); ``step(action)`` with ``action``
    (n_envs, U, 3) = [speed m/s, heading rad, wet_raw] returns ``(obs, reward (n_envs, U),
    terminated (n_envs,), truncated (n_envs,), info)``.

    With ``dynamics.enabled`` the devices consume energy every slot (:mod:`uav_wet.sim.dynamics`):
    each episode's hidden demand is drawn from an episode seed, ``reset(episode_seeds=...)``'s or
    one drawn from the generator per episode (auto-reset too).

    An episode lasts T = ``scenario.n_slots`` slots and ends by time limit: ``truncated`` is true
    and ``terminated`` is always false (the observation carries no clock, so learners bootstrap
    through the end). Finished environments reset themselves when ``auto_reset`` is true; the
    observation they return is then the new episode's first one, and ``info['final_obs']`` holds
    the last observation of the finished episode.

    Non-finite actions: ``step`` raises ``ValueError`` naming the first offending environment and
    UAV and changes nothing (a NaN action is a bug in the caller; the ROS 2 world node, which must
    survive bad commands, replaces a non-finite command by the safe action and counts it).

    ``info`` (arrays over environments; per-episode entries are meaningful where ``done``):
      ``done`` (n,) bool; ``final_obs`` (n, U, M); ``similarity`` (n, U, U) Z of the returned obs;
      ``final_similarity`` (n, U, U) Z of ``final_obs``; ``harvested`` (n, I) mW*s; ``wet`` (n, U);
      ``penalty`` (n, U); ``uav_battery`` (n, U) W*s after the slot (before any reset);
      ``satisfied`` (n, I) bool after the slot; ``h_total`` (n,) eq. (8); ``hoe_area`` (n,);
      ``episode_return`` (n,) r_ac = (1/U) sum_t sum_u r_u[t]; ``collisions`` (n,) and
      ``out_of_area`` (n,) counts of PEN^0 / PEN^1 flags so far in the episode;
      ``slots_to_all_satisfied`` (n,) int, -1 while some device is unsatisfied.
    """

    def __init__(self, params: Params, n_envs: int = 1, seed: int | None = None,
                 dtype: type = np.float32, auto_reset: bool = True):
        if n_envs < 1:
            raise ValueError(f'n_envs must be >= 1, got {n_envs}')
        self.params = params
        self.n_envs = n_envs
        self.auto_reset = auto_reset
        self.model = Model(params, dtype)
        self.rng = np.random.default_rng(seed)
        s = params.scenario
        self.n_uavs, self.n_devices, self.n_slots = s.n_uavs, s.n_devices, s.n_slots
        self.obs_dim = params.obs_dim
        self.state: State | None = None
        self.demand = Demand(params, n_envs) if params.dynamics.enabled else None
        # Per-episode accumulators (eq. 8 needs every H_i[t] of devices unsatisfied at the end).
        self._hoe_sum = np.zeros((n_envs, self.n_devices))
        self._return = np.zeros(n_envs)
        self._collisions = np.zeros(n_envs, dtype=np.int64)
        self._out = np.zeros(n_envs, dtype=np.int64)
        self._all_sat = np.full(n_envs, -1, dtype=np.int64)

    # -- resets ---------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, init: InitialCondition | None = None,
              episode_seeds: Any = None) -> np.ndarray:
        """Start every environment anew; ``seed`` reseeds the generator, ``init`` (batched, n_envs
        first) sets the initial conditions instead of drawing them, ``episode_seeds`` (n_envs,)
        seed each episode's demand under dynamics (else drawn from the generator). Returns the
        observations."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        if init is None:
            init = sample_initial(self.params, self.rng, self.n_envs)
        self._check_init(init)
        self.state = self.model.initial_state(init)
        if self.demand is not None:
            self.demand.reset(self._episode_seeds(self.n_envs) if episode_seeds is None
                              else episode_seeds)
        self._zero_stats(np.ones(self.n_envs, dtype=bool))
        return self.observation()

    def _check_init(self, init: InitialCondition) -> None:
        n, u, i = self.n_envs, self.n_uavs, self.n_devices
        for name, shape in (('uav_xy', (n, u, 2)), ('device_xy', (n, i, 2)),
                            ('device_battery', (n, i))):
            got = np.shape(getattr(init, name))
            if got != shape:
                raise ValueError(f'initial condition {name} has shape {got}, expected {shape}')

    def reset_done(self, mask: np.ndarray) -> None:
        """Reset the environments where ``mask`` (n_envs,) is true with fresh draws."""
        k = int(mask.sum())
        if k == 0:
            return
        ic = self.model.initial_state(sample_initial(self.params, self.rng, k))
        for name, arr in zip(State._fields, ic):
            getattr(self.state, name)[mask] = arr
        if self.demand is not None:
            self.demand.reset(self._episode_seeds(k), mask)
        self._zero_stats(mask)

    def _episode_seeds(self, k: int) -> np.ndarray:
        return self.rng.integers(0, 2 ** 63 - 1, k)

    def _zero_stats(self, mask: np.ndarray) -> None:
        self._hoe_sum[mask] = 0.0
        self._return[mask] = 0.0
        self._collisions[mask] = 0
        self._out[mask] = 0
        thr = self.params.energy.device_threshold
        at_start = (self.state.device_battery[mask] >= thr).all(axis=1)
        self._all_sat[mask] = np.where(at_start, 0, -1)

    # -- observation ----------------------------------------------------------------------------
    def observation(self) -> np.ndarray:
        """Current observations (n_envs, U, 2I+3)."""
        return self.model.observation(self.state)

    def similarity(self) -> np.ndarray:
        """Current similarity matrices Z (n_envs, U, U)."""
        return self.model.similarity(self.state)

    @property
    def device_xy(self) -> np.ndarray:
        """Device positions (n_envs, I, 2) m of the current episodes."""
        return self.state.device_xy

    # -- step -----------------------------------------------------------------------------------
    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                  dict[str, Any]]:
        """Advance every environment one slot; see the class docstring for the returns."""
        if self.state is None:
            raise RuntimeError('call reset() before step()')
        action = np.asarray(action)
        want = (self.n_envs, self.n_uavs, 3)
        if action.shape != want:
            raise ValueError(f'action has shape {action.shape}, expected {want} '
                             '(n_envs, U, [speed, heading, wet_raw])')
        # One cheap reduction first (NaN and +-inf propagate); the exact check only if it fails.
        if not np.isfinite(action.sum()) and not np.isfinite(action).all():
            env, uav, _ = np.argwhere(~np.isfinite(action))[0]
            raise ValueError(f'non-finite action {action[env, uav].tolist()} for environment '
                             f'{env}, UAV {uav}; actions must be finite numbers')
        nxt, res = self.model.step(self.state, action,
                                   None if self.demand is None else self.demand.drain())
        self.state = nxt
        thr = self.params.energy.device_threshold
        satisfied = nxt.device_battery >= thr
        self._hoe_sum += nxt.hoe
        self._return += ph.row_sum(res.reward) / self.n_uavs
        self._collisions += ph.row_sum(res.collision).astype(np.int64)
        self._out += ph.row_sum(res.out_of_area).astype(np.int64)
        all_sat = ph.row_sum(satisfied) == self.n_devices
        newly = (self._all_sat < 0) & all_sat
        self._all_sat[newly] = nxt.t[newly]

        done = nxt.t >= self.n_slots
        final_obs = self.observation()
        final_z = ph.similarity(res.sq_dist, self.params.reward.similarity_rho2)
        info = {
            'done': done,
            'final_obs': final_obs,
            'final_similarity': final_z,
            'harvested': res.harvested,
            'wet': res.wet,
            'penalty': res.penalty,
            'uav_battery': nxt.uav_battery.copy(),
            'satisfied': satisfied,
            'h_total': ph.row_sum(np.where(satisfied, 0.0, self._hoe_sum)),
            'hoe_area': ph.row_sum(self._hoe_sum),
            'episode_return': self._return.copy(),
            'collisions': self._collisions.copy(),
            'out_of_area': self._out.copy(),
            'slots_to_all_satisfied': self._all_sat.copy(),
        }
        if self.auto_reset and done.any():
            self.reset_done(done)
            obs, z = final_obs.copy(), final_z.copy()
            sub = State(*(a[done] for a in self.state))
            obs[done] = self.model.observation(sub)
            z[done] = self.model.similarity(sub)
        else:
            obs, z = final_obs, final_z
        info['similarity'] = z
        terminated = np.zeros(self.n_envs, dtype=bool)
        return obs, res.reward, terminated, done.copy(), info
