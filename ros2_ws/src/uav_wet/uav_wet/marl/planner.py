"""The route-planning baseline ``planner``: assign devices to UAVs, order each UAV's visits, and
check every candidate plan with the model itself.

A *plan* gives every UAV an ordered route of the devices still unsatisfied. A plan is carried
out by :func:`follow` with the primitives of :mod:`uav_wet.marl.options`: each UAV flies straight
at its route's first device that this slot will not satisfy (at min(V_max, d / theta), so it
stops over the device), hovers over it with WET on while it charges, and leaves during the slot
that completes it (it radiates from q[t] before it moves, ``rules.wet_position =
before_move``); with its route done it loiters at the minimum-power speed. WET is on iff the UAV
alone delivers at least P_sen to some unsatisfied device from where it radiates.

Planning, per environment:

1. **Candidates**, ranked by a timing model of the routes: travel ceil(d / (V_max theta)) slots,
   charging ceil(deficit / e1) slots over the device (e1: one UAV overhead, 3.01 mW*s under
   preset A), departure in the last charging slot. Cost = 10^6 (devices finished after T) +
   10^3 (the last completion, "slots to all satisfied") + (the sum of completions, which orders
   the HoE area). Where the plans are few (m! C(m + U - 1, U - 1) <= ``exhaustive_limit``, m
   unsatisfied devices; every plan of the paper's two scenarios) all of them are ranked;
   otherwise plans come from constructions (earliest completion, cheapest insertion, seeded
   random insertion orders) each improved by local search (relocate, swap, 2-opt), as in the
   vehicle-routing literature.
2. **Check with the model**: the ``n_check`` best candidates are rolled out with
   :meth:`~uav_wet.sim.model.Model.step` from the current state to T under :func:`follow`, and the
   plan with the best simulated outcome wins, in this order: every UAV ends with B_u[T] >=
   B_u^min, fewest devices unsatisfied at T, least H_total, fewest slots until every device is
   satisfied, least HoE area, fewest separation violations (PEN^0).
3. **Re-planning**: the winning plan's simulated trajectory is kept; whenever the observed state
   departs from it (a substituted command over ROS 2, another policy in control, a different
   initial state), the planner plans again from the state it sees.

Deterministic: the random insertion orders come from a fixed seed per planning call, so the same
state always gives the same plan.
"""
from __future__ import annotations

from functools import lru_cache
import itertools
import math

import numpy as np

from uav_wet.marl.options import (
    charge_per_slot,
    option_env_action,
    OptionSpace,
    wet_useful,
)
from uav_wet.params import Params
from uav_wet.sim import physics as ph
from uav_wet.sim.model import Model, ObsLayout, State

LATE_COST = 1e6  # per device finished after T
MAKESPAN_COST = 1e3  # per slot of the last completion


# -- the follower: a plan carried out with the options ---------------------------------------
def follow(state: State, routes: np.ndarray, params: Params,
           space: OptionSpace) -> tuple[np.ndarray, np.ndarray]:
    """Options (n, U) (o = 2 j + c, :mod:`uav_wet.marl.options`) and environment actions
    (n, U, 3) that carry out ``routes`` (n, U, L) device indices (-1: none) in ``state``.

    A UAV's target is the first device of its route that is not satisfied at the end of this
    slot (predicted exactly: WET decisions and positions of the slot are known before anyone
    moves); none left: loiter (j = I).
    """
    e = params.energy
    n, u, _ = routes.shape
    i = state.device_xy.shape[1]
    unsat = state.device_battery < e.device_threshold
    wet = wet_useful(state.uav_xy, state.device_xy, unsat, params)
    will_sat = ~unsat | (state.device_battery + predicted_harvest(state, wet, params)
                         >= e.device_threshold)
    rows = np.arange(n)[:, None, None]
    pending = (routes >= 0) & ~will_sat[rows, np.maximum(routes, 0)]
    has = pending.any(axis=2)
    first = np.argmax(pending, axis=2)
    target = np.where(has, np.take_along_axis(routes, first[..., None], axis=2)[..., 0], i)
    option = 2 * target + wet.astype(np.int64)
    return option, option_env_action(option, state.uav_xy, state.device_xy, space)


def predicted_harvest(state: State, wet: np.ndarray, params: Params) -> np.ndarray:
    """E_i^har[t] (n, I) mW*s of this slot for WET decisions ``wet`` (n, U) (eqs. 1, 4, 5), as
    :meth:`Model.step` computes it (same functions, same order)."""
    s, ch = params.scenario, params.channel
    gain = ph.channel_gain(state.uav_xy, state.device_xy, s.altitude, ch)
    p_rx = (ch.tx_power * wet.astype(gain.dtype))[:, :, None] * gain
    curve = ph.HarvesterCurve(params.harvester)
    return curve(ph.sum_over_uavs(p_rx)) * (s.slot_length * ph.MW_PER_W)


# -- the timing model ----------------------------------------------------------------------------
class Timing:
    """Travel and charging slots of one environment's state (the candidates' ranking model)."""

    def __init__(self, state: State, env: int, params: Params, e1: float):
        s, e = params.scenario, params.energy
        step = s.max_speed * s.slot_length
        self.t0 = int(state.t[env])
        self.horizon = s.n_slots
        b = state.device_battery[env]
        self.devices = [int(k) for k in np.flatnonzero(b < e.device_threshold)]
        dev_xy = state.device_xy[env][self.devices]
        uav_xy = state.uav_xy[env]
        deficit = e.device_threshold - b[self.devices]
        self.charge = np.maximum(np.ceil(deficit / e1 - 1e-9), 1).astype(np.int64)  # (m,)

        def slots(d: np.ndarray) -> np.ndarray:
            return np.where(d > 1e-9, np.ceil(d / step - 1e-9), 0).astype(np.int64)

        self.from_uav = slots(np.hypot(*(uav_xy[:, None, :] - dev_xy[None]).transpose(2, 0, 1)))
        self.between = slots(np.hypot(*(dev_xy[:, None, :] - dev_xy[None]).transpose(2, 0, 1)))
        # Python lists for the local search (scalar access is much faster than numpy's).
        self._charge = self.charge.tolist()
        self._from = self.from_uav.tolist()
        self._between = self.between.tolist()

    @property
    def m(self) -> int:
        return len(self.devices)

    def route(self, u: int, route: list[int]) -> tuple[float, int, int]:
        """(sum of completions, last completion, late devices) of UAV ``u``'s ``route`` (local
        device numbers 0..m-1), completions in slots from now."""
        total, time, late, prev = 0.0, 0, 0, -1
        limit = self.horizon - self.t0
        for k in route:
            time += self._from[u][k] if prev < 0 else self._between[prev][k]
            done = time + self._charge[k]
            total += done
            late += done > limit
            time, prev = done - 1, k
        return total, time + 1 if route else 0, late

    def cost(self, routes: list[list[int]]) -> float:
        total, makespan, late = 0.0, 0, 0
        for u, r in enumerate(routes):
            t, ms, lt = self.route(u, r)
            total += t
            makespan = max(makespan, ms)
            late += lt
        return LATE_COST * late + MAKESPAN_COST * makespan + total


@lru_cache(maxsize=64)
def _ordered_partitions(m: int, u: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All ways to give m devices to u UAVs as ordered routes: permutations (P, m) and cuts
    (C, .): owner (C, m), first-of-route flag (C, m), route start index (C, m)."""
    perms = np.array(list(itertools.permutations(range(m))), dtype=np.int64).reshape(-1, m)
    owners, firsts, starts = [], [], []
    # Compositions of m into u parts (empty routes allowed), by stars and bars.
    for bars in itertools.combinations(range(m + u - 1), u - 1):
        lengths, prev = [], -1
        for b in (*bars, m + u - 1):
            lengths.append(b - prev - 1)
            prev = b
        owner, first, start, pos = [], [], [], 0
        for k, ln in enumerate(lengths):
            owner += [k] * ln
            first += [True] + [False] * (ln - 1) if ln else []
            start += [pos] * ln
            pos += ln
        owners.append(owner)
        firsts.append(first)
        starts.append(start)
    return (perms, np.array(owners, dtype=np.int64).reshape(-1, m),
            np.array(firsts, dtype=bool).reshape(-1, m),
            np.array(starts, dtype=np.int64).reshape(-1, m))


def n_plans(m: int, u: int) -> int:
    """Number of plans (ordered routes of m devices over u UAVs): m! C(m + u - 1, u - 1)."""
    return math.factorial(m) * math.comb(m + u - 1, u - 1)


def exhaustive_candidates(tm: Timing, n_uavs: int, k: int) -> list[list[list[int]]]:
    """The ``k`` best plans by the timing model among all of them."""
    m = tm.m
    perms, owner, first, start = _ordered_partitions(m, n_uavs)
    charge = tm.charge[perms]  # (P, m)
    between = np.zeros(perms.shape, dtype=np.int64)
    between[:, 1:] = tm.between[perms[:, :-1], perms[:, 1:]]
    from_uav = tm.from_uav[owner[None, :, :], perms[:, None, :]]  # (P, C, m)
    travel = np.where(first[None], from_uav, between[:, None, :])
    inc = travel + (charge - 1)[:, None, :]
    cs = np.cumsum(inc, axis=2)
    pad = np.concatenate([np.zeros(cs.shape[:2] + (1,), dtype=np.int64), cs], axis=2)
    offset = np.take_along_axis(pad, np.broadcast_to(start[None], cs.shape), axis=2)
    done = cs - offset + 1  # (P, C, m) completion of each position, slots from now
    late = (done > tm.horizon - tm.t0).sum(axis=2)
    cost = LATE_COST * late + MAKESPAN_COST * done.max(axis=2) + done.sum(axis=2)
    flat = cost.ravel()
    k = min(k, flat.size)
    best = np.argpartition(flat, k - 1)[:k]
    best = best[np.lexsort((best, flat[best]))]  # by cost, ties by enumeration order
    out = []
    for idx in best:
        p, c = divmod(int(idx), owner.shape[0])
        routes: list[list[int]] = [[] for _ in range(n_uavs)]
        for j in range(m):
            routes[int(owner[c, j])].append(int(perms[p, j]))
        out.append(routes)
    return out


def _local_search(tm: Timing, routes: list[list[int]], max_passes: int = 50) -> list[list[int]]:
    """First-improvement local search over relocate, swap and 2-opt moves (timing-model cost)."""
    routes = [list(r) for r in routes]
    u = len(routes)
    parts = [tm.route(k, r) for k, r in enumerate(routes)]

    def total(parts: list[tuple[float, int, int]]) -> float:
        return (LATE_COST * sum(p[2] for p in parts) + MAKESPAN_COST * max(p[1] for p in parts)
                + sum(p[0] for p in parts))

    best = total(parts)
    for _ in range(max_passes):
        improved = False
        # Relocate: move one device to another place (any route).
        for a in range(u):
            for pa in range(len(routes[a])):
                dev = routes[a][pa]
                ra = routes[a][:pa] + routes[a][pa + 1:]
                part_a = tm.route(a, ra)
                for b in range(u):
                    base = ra if b == a else routes[b]
                    for pb in range(len(base) + 1):
                        if b == a and pb == pa:
                            continue
                        rb = base[:pb] + [dev] + base[pb:]
                        trial = list(parts)
                        if b == a:
                            trial[a] = tm.route(a, rb)
                        else:
                            trial[a], trial[b] = part_a, tm.route(b, rb)
                        c = total(trial)
                        if c < best - 1e-9:
                            if b == a:
                                routes[a] = rb
                            else:
                                routes[a], routes[b] = ra, rb
                            parts, best, improved = trial, c, True
                            break
                    if improved:
                        break
                if improved:
                    break
            if improved:
                break
        if improved:
            continue
        # Swap: exchange two devices of different routes.
        for a in range(u):
            for b in range(a + 1, u):
                for pa in range(len(routes[a])):
                    for pb in range(len(routes[b])):
                        ra, rb = list(routes[a]), list(routes[b])
                        ra[pa], rb[pb] = rb[pb], ra[pa]
                        trial = list(parts)
                        trial[a], trial[b] = tm.route(a, ra), tm.route(b, rb)
                        c = total(trial)
                        if c < best - 1e-9:
                            routes[a], routes[b] = ra, rb
                            parts, best, improved = trial, c, True
                            break
                    if improved:
                        break
                if improved:
                    break
            if improved:
                break
        if improved:
            continue
        # 2-opt: reverse a stretch of one route.
        for a in range(u):
            r = routes[a]
            for p in range(len(r) - 1):
                for q in range(p + 2, len(r) + 1):
                    ra = r[:p] + r[p:q][::-1] + r[q:]
                    trial = list(parts)
                    trial[a] = tm.route(a, ra)
                    c = total(trial)
                    if c < best - 1e-9:
                        routes[a] = ra
                        parts, best, improved = trial, c, True
                        break
                if improved:
                    break
            if improved:
                break
        if not improved:
            break
    return routes


def _earliest_completion(tm: Timing, n_uavs: int) -> list[list[int]]:
    """Repeatedly append the (UAV, device) pair that completes soonest."""
    routes: list[list[int]] = [[] for _ in range(n_uavs)]
    left = set(range(tm.m))
    while left:
        best = None
        for u in range(n_uavs):
            for k in sorted(left):
                done = tm.route(u, routes[u] + [k])[1]
                if best is None or done < best[0]:
                    best = (done, u, k)
        routes[best[1]].append(best[2])
        left.discard(best[2])
    return routes


def _insertion(tm: Timing, n_uavs: int, order: list[int]) -> list[list[int]]:
    """Insert devices in ``order``, each where it raises the plan's cost least."""
    routes: list[list[int]] = [[] for _ in range(n_uavs)]
    for k in order:
        best = None
        for u in range(n_uavs):
            for p in range(len(routes[u]) + 1):
                trial = [list(r) for r in routes]
                trial[u] = routes[u][:p] + [k] + routes[u][p:]
                c = tm.cost(trial)
                if best is None or c < best[0]:
                    best = (c, trial)
        routes = best[1]
    return routes


def heuristic_candidates(tm: Timing, n_uavs: int, k: int, restarts: int) -> list[list[list[int]]]:
    """Up to ``k`` distinct locally optimal plans from several constructions."""
    rng = np.random.default_rng(0)  # fixed: the same state always gives the same plans
    by_deficit = sorted(range(tm.m), key=lambda d: (-tm._charge[d], d))
    starts = [_earliest_completion(tm, n_uavs), _insertion(tm, n_uavs, by_deficit)]
    starts += [_insertion(tm, n_uavs, [int(v) for v in rng.permutation(tm.m)])
               for _ in range(restarts)]
    seen, out = set(), []
    for routes in starts:
        routes = _local_search(tm, routes)
        key = tuple(tuple(r) for r in routes)
        if key not in seen:
            seen.add(key)
            out.append((tm.cost(routes), len(out), routes))
    out.sort()
    return [r for _, _, r in out[:k]]


# -- the policy ----------------------------------------------------------------------------------
class PlannerPolicy:
    """The ``planner`` baseline (see the module docstring); the policy interface of
    :mod:`uav_wet.marl.baselines`.

    ``exhaustive_limit``: rank every plan when there are at most this many; ``n_check``: plans
    checked with the model per planning; ``restarts``: random insertion orders of the
    heuristic search.
    """

    def __init__(self, params: Params, seed: int = 0, exhaustive_limit: int = 120_000,
                 n_check: int = 12, restarts: int = 4):
        self.params = params
        s = params.scenario
        self.n_uavs, self.n_devices = s.n_uavs, s.n_devices
        self.space = OptionSpace.from_params(params)
        self.e1 = charge_per_slot(params)
        self.model = Model(params, np.float64)
        self.exhaustive_limit = exhaustive_limit
        self.n_check = n_check
        self.restarts = restarts
        self.routes: np.ndarray | None = None
        self.expected: list[list[State] | None] = []
        self.plans_made = 0
        self.last_option: np.ndarray | None = None

    def reset(self, n_envs: int) -> None:
        """Forget every plan."""
        self.routes = np.full((n_envs, self.n_uavs, self.n_devices), -1, dtype=np.int64)
        self.expected = [None] * n_envs

    # -- planning ---------------------------------------------------------------------------
    def candidates(self, state: State, env: int) -> list[list[list[int]]]:
        """Candidate plans (routes of device indices) for environment ``env`` of ``state``."""
        tm = Timing(state, env, self.params, self.e1)
        if tm.m == 0:
            return [[[] for _ in range(self.n_uavs)]]
        if n_plans(tm.m, self.n_uavs) <= self.exhaustive_limit:
            local = exhaustive_candidates(tm, self.n_uavs, self.n_check)
        else:
            local = heuristic_candidates(tm, self.n_uavs, self.n_check, self.restarts)
        return [[[tm.devices[k] for k in r] for r in routes] for routes in local]

    def plan(self, state: State, envs: list[int]) -> None:
        """Plan anew for environments ``envs`` (every candidate checked with the model)."""
        if not envs:
            return
        cands = [self.candidates(state, k) for k in envs]
        owner = np.array([k for k, c in zip(envs, cands) for _ in c])
        routes = np.full((len(owner), self.n_uavs, self.n_devices), -1, dtype=np.int64)
        j = 0
        for c in cands:
            for plan in c:
                for u, r in enumerate(plan):
                    routes[j, u, :len(r)] = r
                j += 1
        start = State(*(np.asarray(a)[owner].copy() for a in state))
        score, trajectory = self.simulate(start, routes)
        j = 0
        for k, c in zip(envs, cands):
            sl = slice(j, j + len(c))
            best = j + int(np.lexsort(score[sl].T[::-1])[0])
            self.routes[k] = routes[best]
            self.expected[k] = [State(*(a[best:best + 1] for a in st)) for st in trajectory]
            j += len(c)
        self.plans_made += len(envs)

    def simulate(self, start: State, routes: np.ndarray) -> tuple[np.ndarray, list[State]]:
        """Roll every plan out with :meth:`Model.step` to T. Returns scores (N, 6), lower is
        better, and the states from the start on (the trajectory the plan predicts)."""
        p = self.params
        s, e = p.scenario, p.energy
        state = start
        n = routes.shape[0]
        hoe_sum = np.zeros((n, self.n_devices))
        first_all = np.where((state.device_battery >= e.device_threshold).all(axis=1),
                             state.t, s.n_slots + 1).astype(np.int64)
        trajectory = [state]
        collisions = np.zeros(n)
        while int(state.t.min()) < s.n_slots:
            _, action = follow(state, routes, p, self.space)
            state, res = self.model.step(state, action)
            collisions += res.collision.sum(axis=1)
            trajectory.append(state)
            hoe_sum += state.hoe
            done = (state.device_battery >= e.device_threshold).all(axis=1)
            first_all = np.where(done & (first_all > s.n_slots), state.t, first_all)
        unsat = state.device_battery < e.device_threshold
        low = (state.uav_battery < e.uav_battery_min).sum(axis=1)
        score = np.stack([low, unsat.sum(axis=1), np.where(unsat, hoe_sum, 0.0).sum(axis=1),
                          first_all, hoe_sum.sum(axis=1), collisions],
                         axis=1).astype(np.float64)
        return score, trajectory

    def _on_plan(self, state: State, k: int) -> bool:
        exp = self.expected[k]
        if exp is None:
            return False
        t = int(state.t[k]) - int(exp[0].t[0])
        if not 0 <= t < len(exp):
            return False
        want = exp[t]
        return all(np.array_equal(np.asarray(getattr(state, f))[k:k + 1], getattr(want, f))
                   for f in ('uav_xy', 'uav_battery', 'device_battery', 'hoe', 't'))

    # -- the policy interface ---------------------------------------------------------------
    def act(self, obs: np.ndarray, device_xy: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Actions (n, U, 3) of the plans (planning anew where the state left its plan)."""
        state = ObsLayout.of(obs).state(obs, device_xy, t)
        n = state.uav_xy.shape[0]
        if self.routes is None or self.routes.shape[0] != n:
            self.reset(n)
        stale = [k for k in range(n) if not self._on_plan(state, k)]
        self.plan(state, stale)
        option, action = follow(state, self.routes, self.params, self.space)
        self.last_option = option
        return action


__all__ = ['PlannerPolicy', 'follow', 'n_plans', 'predicted_harvest']
