"""Candidate plans of the route-planning baseline (:mod:`uav_wet.act.planner`, step 1): the
timing model that ranks plans, every plan where they are few, and constructions improved by local
search (relocate, swap, 2-opt) where they are many.

A plan gives each UAV an ordered route of local device numbers 0..m-1 (the devices still
unsatisfied, :attr:`Timing.devices`).
"""
from __future__ import annotations

from functools import lru_cache
import itertools
import math

import numpy as np

from uav_wet.params import Params
from uav_wet.sim.model import State
from uav_wet.sim.slots import SlotFacts

LATE_COST = 1e6  # per device finished after T
MAKESPAN_COST = 1e3  # per slot of the last completion


# -- the timing model ----------------------------------------------------------------------------
class Timing:
    """Travel and charging slots of one environment's state (the candidates' ranking model)."""

    def __init__(self, state: State, env: int, params: Params, facts: SlotFacts):
        s, e = params.scenario, params.energy
        self.t0 = int(state.t[env])
        self.horizon = s.n_slots
        b = state.device_battery[env]
        self.devices = [int(k) for k in np.flatnonzero(b < e.device_threshold)]
        dev_xy = state.device_xy[env][self.devices]
        uav_xy = state.uav_xy[env]
        deficit = e.device_threshold - b[self.devices]
        self.charge = facts.charge_slots(deficit)  # (m,)
        slots = facts.flight_slots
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
