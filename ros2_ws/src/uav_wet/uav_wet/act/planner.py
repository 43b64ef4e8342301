"""The route-planning baseline ``planner``: assign devices to UAVs, order each UAV's visits, and
check every candidate plan with the model itself.

A *plan* gives every UAV an ordered route of the devices still unsatisfied. A plan is carried
out by :func:`follow` with the primitives of :mod:`uav_wet.act.options`: each UAV flies straight
at its route's first device that this slot will not satisfy (at min(V_max, d / theta), so it
stops over the device), hovers over it with WET on while it charges, and leaves during the slot
that completes it (it radiates from q[t] before it moves, ``rules.wet_position =
before_move``); with its route done it loiters at the minimum-power speed. WET is on iff the UAV
alone delivers at least P_sen to some unsatisfied device from where it radiates.

Planning, per environment:

1. **Candidates**, ranked by a timing model of the routes (the slot arithmetic of
   :class:`uav_wet.sim.slots.SlotFacts`): travel ceil(d / (V_max theta)) slots, charging
   ceil(deficit / e1) slots over the device (e1: one UAV overhead, 3.01 mW*s under preset A),
   departure in the last charging slot. Cost = 10^6 (devices finished after T) +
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
   satisfied, least HoE area, fewest separation violations (PEN^0). When the winner still leaves
   some UAV below B_u^min, its routes are cut short (the last devices of the UAVs that end low
   dropped, checked with the model the same way): a plan that keeps the batteries by serving
   fewer devices is preferred to one that serves them all and breaks B_u^min.
3. **Re-planning**: the winning plan's simulated trajectory is kept; whenever the observed state
   departs from it (a substituted command over ROS 2, another policy in control, a different
   initial state), the planner plans again from the state it sees.

Deterministic: the random insertion orders come from a fixed seed per planning call, so the same
state always gives the same plan.
"""
from __future__ import annotations

import numpy as np

from uav_wet.act.options import option_env_action, OptionSpace
from uav_wet.act.routes import exhaustive_candidates, heuristic_candidates, n_plans, Timing
from uav_wet.params import Params
from uav_wet.sim.model import Model, ObsLayout, State
from uav_wet.sim.slots import SlotFacts


# -- the follower: a plan carried out with the options ---------------------------------------
def follow(state: State, routes: np.ndarray, facts: SlotFacts,
           space: OptionSpace) -> tuple[np.ndarray, np.ndarray]:
    """Options (n, U) (o = 2 j + c, :mod:`uav_wet.act.options`) and environment actions
    (n, U, 3) that carry out ``routes`` (n, U, L) device indices (-1: none) in ``state``.

    A UAV's target is the first device of its route that is not satisfied at the end of this
    slot (predicted exactly: WET decisions and positions of the slot are known before anyone
    moves); none left: loiter (j = I).
    """
    thr = facts.params.energy.device_threshold
    n, u, _ = routes.shape
    i = state.device_xy.shape[1]
    unsat = state.device_battery < thr
    wet = facts.wet_useful(state.uav_xy, state.device_xy, unsat)
    will_sat = ~unsat | (state.device_battery + facts.harvest(state.uav_xy, state.device_xy, wet)
                         >= thr)
    rows = np.arange(n)[:, None, None]
    pending = (routes >= 0) & ~will_sat[rows, np.maximum(routes, 0)]
    has = pending.any(axis=2)
    first = np.argmax(pending, axis=2)
    target = np.where(has, np.take_along_axis(routes, first[..., None], axis=2)[..., 0], i)
    option = 2 * target + wet.astype(np.int64)
    return option, option_env_action(option, state.uav_xy, state.device_xy, space)


# -- the policy ----------------------------------------------------------------------------------
class PlannerPolicy:
    """The ``planner`` baseline (see the module docstring); the policy interface of
    :mod:`uav_wet.act.baselines`.

    ``exhaustive_limit``: rank every plan when there are at most this many; ``n_check``: plans
    checked with the model per planning; ``restarts``: random insertion orders of the
    heuristic search.
    """

    def __init__(self, params: Params, seed: int = 0, exhaustive_limit: int = 120_000,
                 n_check: int = 12, restarts: int = 4):
        self.params = params
        s = params.scenario
        self.n_uavs, self.n_devices = s.n_uavs, s.n_devices
        self.facts = SlotFacts.of(params)
        self.space = OptionSpace.from_params(params, self.facts)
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
        tm = Timing(state, env, self.params, self.facts)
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
            if score[best, 0] > 0:  # some UAV ends below B_u^min: try serving fewer devices
                self._keep_batteries(state, k, score[best], trajectory[-1].uav_battery[best])
            j += len(c)
        self.plans_made += len(envs)

    def _keep_batteries(self, state: State, k: int, score: np.ndarray,
                        final_battery: np.ndarray, rounds: int = 4) -> None:
        """The plan of environment ``k`` leaves some UAV below B_u^min at T: its routes cut
        short, the last devices of the UAVs that end low dropped (one UAV at a time, or every
        such UAV by the same count), checked with the model; a cut plan wins when it keeps more
        batteries (the plan's score ranks B_u^min first). Repeated while a UAV still ends low."""
        b_min = self.params.energy.uav_battery_min
        one = State(*(np.asarray(a)[k:k + 1].copy() for a in state))
        for _ in range(rounds):
            routes = self.routes[k]
            low = [u for u in range(self.n_uavs) if final_battery[u] < b_min]
            length = (routes >= 0).sum(axis=1)
            variants = []
            for cut in range(1, int(length.max()) + 1):
                for group in [[u] for u in low] + ([low] if len(low) > 1 else []):
                    v = routes.copy()
                    for u in group:
                        keep = max(int(length[u]) - cut, 0)
                        v[u, keep:] = -1
                    if not np.array_equal(v, routes):
                        variants.append(v)
            if not variants:
                return
            batch = np.stack(variants)
            start = State(*(np.repeat(a, len(variants), axis=0) for a in one))
            scores, trajectory = self.simulate(start, batch)
            best = int(np.lexsort(scores.T[::-1])[0])
            if tuple(scores[best]) >= tuple(score):
                return
            self.routes[k], score = batch[best], scores[best]
            self.expected[k] = [State(*(a[best:best + 1] for a in st)) for st in trajectory]
            final_battery = trajectory[-1].uav_battery[best]
            if score[0] == 0:
                return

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
            _, action = follow(state, routes, self.facts, self.space)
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
        option, action = follow(state, self.routes, self.facts, self.space)
        self.last_option = option
        return action


__all__ = ['PlannerPolicy', 'Timing', 'follow', 'heuristic_candidates', 'n_plans']
