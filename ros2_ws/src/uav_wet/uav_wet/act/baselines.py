"""Baseline policies that need no learning: ``random``, ``hover`` and ``greedy``.

Every policy, learned or not, has the same interface:

* ``reset(n_envs)`` before an episode batch starts;
* ``act(obs, device_xy, t) -> action``: what the UAVs of a deployed system receive each slot:
  ``obs`` (n, U, 2I+3) the team's local states s_u (docs/model.md), ``device_xy`` (n, I, 2) the
  device map (m), ``t`` (n,) the slot index; ``action`` (n, U, 3) = [speed m/s, heading rad,
  wet_raw] with WET on iff wet_raw >= 0.

Those three hold the whole simulator state (:meth:`uav_wet.sim.model.ObsLayout.state`), which the
heuristics below reconstruct; no policy is handed the simulator itself.
"""
from __future__ import annotations

import math

import numpy as np

from uav_wet.errors import UserError
from uav_wet.params import Params
from uav_wet.sim.model import ObsLayout, State
from uav_wet.sim.slots import border_distance, heading_wrap, SlotFacts

BASELINES = ('random', 'hover', 'greedy', 'planner', 'random_options')

# Small HoE added to every score so that all-zero HoE (initial_hoe: 0 at t = 0) still ranks
# devices by distance; negligible next to the H_i >= 1 of every unsatisfied device after t = 0.
_HOE_FLOOR = 1e-3


def _check_shapes(obs: np.ndarray, device_xy: np.ndarray, n_uavs: int) -> int:
    n = np.shape(obs)[0]
    if np.ndim(obs) != 3 or np.shape(obs)[1] != n_uavs or np.shape(device_xy)[0] != n:
        raise ValueError(f'observation {np.shape(obs)} / device map {np.shape(device_xy)} do not '
                         f'match U = {n_uavs} UAVs')
    return n


class RandomPolicy:
    """Uniform actions over the action box: speed in [0, V_max], heading in [-pi, pi),
    wet_raw in [-1, 1) (so WET is on half of the time). Seeded; ``reset`` restarts the stream,
    so the same seed gives the same actions for the same batch."""

    def __init__(self, params: Params, seed: int = 0):
        self.params = params
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self, n_envs: int) -> None:
        """Restart the random stream (the draws depend on ``seed`` and the batch size)."""
        self.rng = np.random.default_rng(self.seed)

    def act(self, obs: np.ndarray, device_xy: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Uniform random actions (n, U, 3)."""
        n = _check_shapes(obs, device_xy, self.params.scenario.n_uavs)
        u = self.params.scenario.n_uavs
        a = np.empty((n, u, 3))
        a[..., 0] = self.rng.uniform(0.0, self.params.scenario.max_speed, (n, u))
        a[..., 1] = self.rng.uniform(-math.pi, math.pi, (n, u))
        a[..., 2] = self.rng.uniform(-1.0, 1.0, (n, u))
        return a


class RandomOptionsPolicy:
    """Uniformly random options of :mod:`uav_wet.act.options` (fly to a random device or
    loiter, WET on or off, drawn anew every slot): what the choice actor's action structure
    achieves with no learning at all. Seeded like :class:`RandomPolicy`."""

    def __init__(self, params: Params, seed: int = 0):
        from uav_wet.act.options import OptionSpace
        self.params = params
        self.seed = seed
        self.space = OptionSpace.from_params(params)
        self.rng = np.random.default_rng(seed)

    def reset(self, n_envs: int) -> None:
        self.rng = np.random.default_rng(self.seed)

    def act(self, obs: np.ndarray, device_xy: np.ndarray, t: np.ndarray) -> np.ndarray:
        from uav_wet.act.options import n_options, option_env_action
        n = _check_shapes(obs, device_xy, self.params.scenario.n_uavs)
        option = self.rng.integers(0, n_options(self.params.scenario.n_devices),
                                   (n, self.params.scenario.n_uavs))
        return option_env_action(option, obs[..., ObsLayout.xy], device_xy, self.space)


class HoverPolicy:
    """Every UAV hovers where it starts with WET on (speed 0, heading 0, wet_raw 1)."""

    def __init__(self, params: Params, seed: int = 0):
        self.params = params

    def reset(self, n_envs: int) -> None:
        """Nothing to reset: the policy has no memory."""

    def act(self, obs: np.ndarray, device_xy: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Hover with WET on, (n, U, 3)."""
        n = _check_shapes(obs, device_xy, self.params.scenario.n_uavs)
        a = np.zeros((n, self.params.scenario.n_uavs, 3))
        a[..., 2] = 1.0
        return a


class GreedyPolicy:
    """Fly to the hungriest nearby unclaimed device, hover over it with WET on until it is
    satisfied, loiter at the minimum-power speed with WET off when no device needs the UAV.

    Per slot, vectorised over environments (the loops run over UAVs only):

    1. *Targets.* A UAV keeps its target device until that device is satisfied (B_i >= B^thr).
       UAVs without one are matched to unsatisfied, unclaimed devices by repeatedly taking the
       (UAV, device) pair with the best score (H_i + 1e-3) / max(d_ui, r_c), d_ui the horizontal
       distance and r_c the one-UAV charging radius (devices already within reach rank by HoE
       alone; the 1e-3 ranks by distance when every HoE is 0). Exact ties go to the lowest UAV,
       then the lowest device index. UAVs left over (more UAVs than unsatisfied devices) loiter.
    2. *Flight.* Straight at the target, at min(V_max, d / theta): it stops over the device
       instead of overshooting, then hovers (speed 0).
    3. *Loiter.* Straight lines at the minimum-power speed V* (``SlotFacts.loiter_speed``),
       reflecting off the area's walls, so every loiter slot costs the least possible energy.
    4. *WET.* On iff the UAV alone delivers at least P_sen to some unsatisfied device from the
       position it radiates from (``rules.wet_position``).
    5. *Separation.* A planned end point closer than d_min to a lower-index UAV's planned end
       point is moved out of reach (pushed out, turned, or held; cheap, not a guarantee).
    6. *Energy reserve.* No step may leave B_u[t+1] < B_u^min + (T - t - 1) P(V*) theta, the
       cheapest way to fly out the remaining slots. An unaffordable step toward a distant target
       becomes a flight toward it at V*; otherwise the UAV gives the target up (another UAV may
       take it in the same slot) and loiters. The reserve outranks separation: a loiter that
       step 5 slowed below V* is flown unchanged instead.

    Every command stays inside the area, so the greedy policy never triggers PEN^1.
    """

    def __init__(self, params: Params, seed: int = 0):
        self.params = params
        s = params.scenario
        self.n_uavs, self.n_devices = s.n_uavs, s.n_devices
        self.facts = SlotFacts.of(params)
        self.loiter_speed = self.facts.loiter_speed
        self.dist_floor = max(self.facts.charging_radius, 1e-3)
        self.area = np.asarray(s.area, dtype=np.float64)
        # Commands stop this far short of a wall so float32 arithmetic never leaves the area.
        self.wall_margin = 1e-6 * float(self.area.max())
        self.target: np.ndarray | None = None
        self.heading: np.ndarray | None = None

    def reset(self, n_envs: int) -> None:
        """Forget targets and loiter headings for a batch of ``n_envs`` environments."""
        self.target = np.full((n_envs, self.n_uavs), -1, dtype=np.int64)
        self.heading = np.full((n_envs, self.n_uavs), np.nan)

    # -- helpers --------------------------------------------------------------------------------
    def _reach(self, xy: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """Distance [m] (n, U) from ``xy`` (n, U, 2) along ``heading`` (n, U) to the area's
        border, less a small margin."""
        return border_distance(xy, heading, self.area, self.wall_margin)

    def _loiter(self, xy: np.ndarray, heading: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Loiter headings (reflected off the walls) and speeds for ``xy`` (n, U, 2)."""
        slot = self.params.scenario.slot_length
        step = self.loiter_speed * slot
        h = heading.copy()
        nx = xy[..., 0] + step * np.cos(h)
        h = np.where((nx < 0.0) | (nx > self.area[0]), math.pi - h, h)
        ny = xy[..., 1] + step * np.sin(h)
        h = np.where((ny < 0.0) | (ny > self.area[1]), -h, h)
        h = heading_wrap(h)
        speed = np.minimum(self.loiter_speed, self._reach(xy, h) / slot)
        return h, speed

    def _plan(self, state: State, target: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                np.ndarray, np.ndarray]:
        """Speed, heading, end point (n, U), (n, U), (n, U, 2) and distance to the target
        (n, U, inf where none) of the unconstrained plan, separation included."""
        s = self.params.scenario
        xy = state.uav_xy.astype(np.float64)
        n = xy.shape[0]
        has = target >= 0
        goal = state.device_xy[np.arange(n)[:, None], np.maximum(target, 0)].astype(np.float64)
        delta = goal - xy
        dist = np.hypot(delta[..., 0], delta[..., 1])
        heading = np.where(dist > 0, np.arctan2(delta[..., 1], delta[..., 0]), 0.0)
        speed = self.facts.stop_speed(dist)
        lh, ls = self._loiter(xy, self.heading)
        heading = np.where(has, heading, lh)
        speed = np.where(has, speed, ls)
        end = xy + (speed * s.slot_length)[..., None] * np.stack(
            [np.cos(heading), np.sin(heading)], axis=-1)
        speed, heading, end = self._separate(xy, speed, heading, end)
        return speed, heading, end, np.where(has, dist, np.inf)

    def _separate(self, xy: np.ndarray, speed: np.ndarray, heading: np.ndarray,
                  end: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Keep planned end points d_min apart (eq. 11's PEN^0 on q[t+1]); lower UAV index
        first. A UAV whose end point comes too close to a lower-index UAV's tries, in order:
        the point just beyond d_min from that UAV (if reachable within V_max theta), its own
        speed on headings turned by +-30, +-60, ... 180 degrees, hovering; if none clears, the
        plan stands (cheap, not a guarantee)."""
        s = self.params.scenario
        d_min = self.params.reward.min_separation
        if d_min <= 0 or self.n_uavs < 2:
            return speed, heading, end
        d_safe = 1.02 * d_min + 1e-6
        slot = s.slot_length
        speed, heading, end = speed.copy(), heading.copy(), end.copy()
        offsets = [k * math.pi / 6 * sign for k in range(1, 7) for sign in (1, -1)][:-1]
        for u in range(1, self.n_uavs):
            others = end[:, :u]  # (n, u, 2), already final

            def gap(pt: np.ndarray, others: np.ndarray = others) -> np.ndarray:
                d = pt[:, None, :] - others
                return np.hypot(d[..., 0], d[..., 1]).min(axis=1)

            todo = gap(end[:, u]) < d_safe
            if not todo.any():
                continue
            # Candidate 1: pushed out from the nearest conflicting end point.
            d = end[:, u][:, None, :] - others
            dd = np.hypot(d[..., 0], d[..., 1])
            near = others[np.arange(end.shape[0]), np.argmin(dd, axis=1)]
            diff = end[:, u] - near
            back = xy[:, u] - near
            dn, db = np.hypot(*diff.T), np.hypot(*back.T)
            unit = np.where((dn > 1e-9)[:, None], diff / np.maximum(dn, 1e-12)[:, None],
                            np.where((db > 1e-9)[:, None],
                                     back / np.maximum(db, 1e-12)[:, None], [1.0, 0.0]))
            pushed = np.clip(near + d_safe * unit, self.wall_margin,
                             self.area - self.wall_margin)
            delta = pushed - xy[:, u]
            dist = np.hypot(*delta.T)
            cands = [(np.where(dist > 0, np.arctan2(delta[:, 1], delta[:, 0]), 0.0),
                      dist / slot, dist <= s.max_speed * slot)]
            # Candidates 2..: the same speed on turned headings, then hovering.
            for off in offsets:
                cands.append((heading[:, u] + off, speed[:, u], speed[:, u] > 0))
            cands.append((heading[:, u], np.zeros_like(speed[:, u]), np.ones_like(todo)))
            for h, sp, feasible in cands:
                h = heading_wrap(h)
                sp = np.minimum(sp, self._reach(xy[:, u:u + 1], h[:, None])[:, 0] / slot)
                pt = xy[:, u] + (sp * slot)[:, None] * np.stack([np.cos(h), np.sin(h)], -1)
                take = todo & feasible & (gap(pt) >= d_min * 1.001)
                heading[take, u], speed[take, u], end[take, u] = h[take], sp[take], pt[take]
                todo &= ~take
                if not todo.any():
                    break
        return speed, heading, end

    def _wet(self, state: State, end: np.ndarray, unsat: np.ndarray) -> np.ndarray:
        """C_u (n, U) bool: on iff the UAV alone gives some unsatisfied device >= P_sen."""
        tx_xy = state.uav_xy if self.params.rules.wet_position == 'before_move' else end
        return self.facts.wet_useful(tx_xy, state.device_xy, unsat)

    def _assign(self, state: State, target: np.ndarray, unsat: np.ndarray,
                excluded: np.ndarray) -> np.ndarray:
        """Greedy matching of free, non-excluded UAVs to unsatisfied unclaimed devices."""
        n, u, i = target.shape[0], self.n_uavs, self.n_devices
        target = target.copy()
        rows = np.arange(n)
        claimed = np.zeros((n, i), dtype=bool)
        for k in range(u):
            has = target[:, k] >= 0
            claimed[rows[has], target[has, k]] = True
        diff = state.uav_xy[:, :, None, :] - state.device_xy[:, None, :, :]
        dist = np.hypot(diff[..., 0], diff[..., 1]).astype(np.float64)
        score = (state.hoe.astype(np.float64) + _HOE_FLOOR)[:, None, :] / np.maximum(
            dist, self.dist_floor)
        ok = (unsat & ~claimed)[:, None, :] & ((target < 0) & ~excluded)[:, :, None]
        score = np.where(ok, score, -np.inf).reshape(n, u * i)
        for _ in range(min(u, i)):
            k = np.argmax(score, axis=1)  # first maximum: lowest UAV, then device index
            good = np.isfinite(score[rows, k])
            if not good.any():
                break
            uu, ii = np.divmod(k[good], i)
            r = rows[good]
            target[r, uu] = ii
            s3 = score.reshape(n, u, i)
            s3[r, uu, :] = -np.inf
            s3[r, :, ii] = -np.inf
        return target

    # -- the policy -----------------------------------------------------------------------------
    def act(self, obs: np.ndarray, device_xy: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Greedy actions (n, U, 3) = [speed m/s, heading rad, wet_raw +-1]."""
        p = self.params
        s, e = p.scenario, p.energy
        n = _check_shapes(obs, device_xy, self.n_uavs)
        state = ObsLayout.of(obs).state(obs, device_xy, t)
        if self.target is None or self.target.shape[0] != n:
            self.reset(n)
        # An environment at t = 0 starts a new episode (auto-reset): forget its memory.
        fresh = np.asarray(state.t) == 0
        self.target[fresh] = -1
        self.heading[fresh] = np.nan
        xy = state.uav_xy.astype(np.float64)
        centre = 0.5 * self.area
        start_heading = np.arctan2(centre[1] - xy[..., 1], centre[0] - xy[..., 0])
        self.heading = np.where(np.isnan(self.heading), start_heading, self.heading)

        unsat = state.device_battery < e.device_threshold
        rows = np.arange(n)[:, None]
        target = np.where((self.target >= 0) & unsat[rows, np.maximum(self.target, 0)],
                          self.target, -1)
        battery = state.uav_battery.astype(np.float64)
        remaining = s.n_slots - np.asarray(state.t, dtype=np.float64)[:, None] - 1.0
        floor = e.uav_battery_min + self.facts.reserve(remaining)
        cost = self.facts.energy

        excluded = np.zeros((n, self.n_uavs), dtype=bool)
        for _ in range(self.n_uavs + 1):
            target = self._assign(state, target, unsat, excluded)
            speed, heading, end, dist = self._plan(state, target)
            wet = self._wet(state, end, unsat)
            affordable = battery - cost(speed, wet) >= floor
            stuck = (target >= 0) & ~affordable
            if not stuck.any():
                break
            # Far from the target: approach at V* (the cheapest flight) with WET off.
            far = stuck & (dist >= self.loiter_speed * s.slot_length)
            slow = np.where(far, np.minimum(self.loiter_speed, self._reach(xy, heading) /
                                            s.slot_length), speed)
            far &= battery - cost(slow, np.zeros_like(slow)) >= floor
            if far.any():
                speed = np.where(far, slow, speed)
                wet = wet & ~far
                stuck &= ~far
            if not stuck.any():
                break
            target = np.where(stuck, -1, target)
            excluded |= stuck
        # Anything still unaffordable (also a loiter turned or slowed to keep d_min) plainly
        # loiters with WET off: the energy reserve comes before separation.
        lh, ls = self._loiter(xy, self.heading)
        give_up = battery - cost(speed, wet) < floor
        target = np.where(give_up, -1, target)
        speed = np.where(give_up, ls, speed)
        heading = np.where(give_up, lh, heading)
        wet = wet & ~give_up

        # Loitering UAVs keep their (reflected) heading for the next slot.
        loiter = target < 0
        self.heading = np.where(loiter, heading, self.heading)
        self.target = target
        action = np.empty((n, self.n_uavs, 3))
        action[..., 0] = speed
        action[..., 1] = heading
        action[..., 2] = np.where(wet, 1.0, -1.0)
        return action


_CLASSES = {'random': RandomPolicy, 'hover': HoverPolicy, 'greedy': GreedyPolicy,
            'random_options': RandomOptionsPolicy}


def make_baseline(name: str, params: Params, seed: int = 0):
    """The baseline policy ``name`` (one of :data:`BASELINES`) for ``params``; ``seed`` drives
    the random policy's draws."""
    if name == 'planner':  # its own module (it imports this one)
        from uav_wet.act.planner import PlannerPolicy
        return PlannerPolicy(params, seed)
    if name not in _CLASSES:
        raise UserError(f'unknown baseline {name!r}; allowed: {", ".join(BASELINES)}')
    return _CLASSES[name](params, seed)


__all__ = ['BASELINES', 'GreedyPolicy', 'HoverPolicy', 'RandomOptionsPolicy', 'RandomPolicy',
           'make_baseline']
