"""One slot of the system model for a batch of environments: the single implementation shared by
:class:`~uav_wet.sim.vec_env.VecEnv`, ``uav-wet replay``, evaluation and the ROS 2 world node.

Time convention (docs/model.md): X[t] is the value at the start of slot t. In slot t each UAV
radiates from q_u[t] (``rules.wet_position = before_move``) and flies to q_u[t+1]; the slot
produces E_i^har[t], B_i[t+1], H_i[t+1], B_u[t+1] and r_u[t].
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from uav_wet.params import Params
from uav_wet.sim import physics as ph


class State(NamedTuple):
    """Simulation state at the start of a slot; environment dimension first."""

    uav_xy: np.ndarray  # (n, U, 2) m
    uav_battery: np.ndarray  # (n, U) W*s
    device_xy: np.ndarray  # (n, I, 2) m
    device_battery: np.ndarray  # (n, I) mW*s
    hoe: np.ndarray  # (n, I) H_i[t]
    t: np.ndarray  # (n,) int, slot index


@dataclass(frozen=True)
class ObsLayout:
    """Where each quantity sits in a UAV's local state s_u = [x_u, y_u, H_1..H_I, B_1..B_I, B_u]
    (docs/model.md, length M = 2I + 3), the observation every policy and network reads.

    A team's joint observation (n, U, M) together with the device map (n, I, 2) and the slot
    index (n,), which is what the UAVs of a deployed system receive, holds the whole simulator
    :class:`State` (:meth:`state`): the policies act on that, never on the simulator itself.
    """

    n_devices: int

    xy = slice(0, 2)

    @classmethod
    def of(cls, obs: np.ndarray) -> ObsLayout:
        """The layout of observations ``obs`` (..., M)."""
        m = np.shape(obs)[-1]
        if m < 3 or (m - 3) % 2:
            raise ValueError(f'an observation of length {m} is no local state (length 2I + 3)')
        return cls((m - 3) // 2)

    @property
    def dim(self) -> int:
        return 2 * self.n_devices + 3

    @property
    def hoe(self) -> slice:
        return slice(2, 2 + self.n_devices)

    @property
    def device_battery(self) -> slice:
        return slice(2 + self.n_devices, 2 + 2 * self.n_devices)

    @property
    def uav_battery(self) -> int:
        return 2 + 2 * self.n_devices

    def build(self, uav_xy: np.ndarray, hoe: np.ndarray, device_battery: np.ndarray,
              uav_battery: np.ndarray, dtype=np.float64) -> np.ndarray:
        """The joint observation (n, U, M) from (n, U, 2) positions, the (n, I) device HoE and
        batteries (the same in every UAV's s_u) and the (n, U) UAV batteries."""
        n, u = np.shape(uav_battery)
        obs = np.empty((n, u, self.dim), dtype=dtype)
        obs[:, :, self.xy] = uav_xy
        obs[:, :, self.hoe] = np.asarray(hoe)[:, None, :]
        obs[:, :, self.device_battery] = np.asarray(device_battery)[:, None, :]
        obs[:, :, self.uav_battery] = uav_battery
        return obs

    def state(self, obs: np.ndarray, device_xy: np.ndarray, t: np.ndarray) -> State:
        """The simulator state that a joint observation (n, U, M), the device map (n, I, 2) and
        the slot index (n,) describe."""
        obs = np.array(obs)  # a copy: a policy may keep the state while obs changes
        return State(uav_xy=obs[..., self.xy], uav_battery=obs[..., self.uav_battery],
                     device_xy=np.asarray(device_xy),
                     device_battery=obs[:, 0, self.device_battery], hoe=obs[:, 0, self.hoe],
                     t=np.asarray(t).reshape(-1))


class SlotResult(NamedTuple):
    """What slot t produced besides the next state."""

    harvested: np.ndarray  # (n, I) E_i^har[t] mW*s
    wet: np.ndarray  # (n, U) C_u[t] in {0, 1}
    reward: np.ndarray  # (n, U) r_u[t], eq. (9)
    penalty: np.ndarray  # (n, U) r_u1[t], eq. (11)
    collision: np.ndarray  # (n, U) bool PEN^0
    out_of_area: np.ndarray  # (n, U) bool PEN^1
    speed: np.ndarray  # (n, U) flown speed m/s
    sq_dist: np.ndarray  # (n, U, U) squared UAV distances at q[t+1], m^2 (gives Z[t+1])


class InitialCondition(NamedTuple):
    """An episode's initial condition (UAVs start with full batteries)."""

    uav_xy: np.ndarray  # (U, 2) or (n, U, 2) m
    device_xy: np.ndarray  # (I, 2) or (n, I, 2) m
    device_battery: np.ndarray  # (I,) or (n, I) mW*s


def sample_initial(params: Params, rng: np.random.Generator, n: int) -> InitialCondition:
    """``n`` initial conditions: device positions and UAV start points uniform in the area,
    device batteries uniform in ``energy.device_initial_range``. Arrays (n, ...), float64."""
    s, e = params.scenario, params.energy
    area = np.asarray(s.area, dtype=np.float64)
    device_xy = rng.uniform(0.0, 1.0, (n, s.n_devices, 2)) * area
    lo, hi = e.device_initial_range
    device_battery = rng.uniform(lo, hi, (n, s.n_devices))
    uav_xy = rng.uniform(0.0, 1.0, (n, s.n_uavs, 2)) * area
    return InitialCondition(uav_xy, device_xy, device_battery)


def initial_condition(params: Params, seed: int) -> InitialCondition:
    """The initial condition of evaluation episode ``seed`` (``uav-wet evaluate`` draws episode k
    from seed S + k; the ROS 2 world node's ``seed`` parameter uses the same draw). Unbatched."""
    ic = sample_initial(params, np.random.default_rng(seed), 1)
    return InitialCondition(ic.uav_xy[0], ic.device_xy[0], ic.device_battery[0])


class Model:
    """The system model of one :class:`Params`, with its derived constants precomputed."""

    def __init__(self, params: Params, dtype: type = np.float64):
        self.params = params
        self.dtype = np.dtype(dtype)
        self.curve = ph.HarvesterCurve(params.harvester)
        self.expected_energy = params.expected_energy
        self.layout = ObsLayout(params.scenario.n_devices)

    @property
    def n_uavs(self) -> int:
        return self.params.scenario.n_uavs

    @property
    def n_devices(self) -> int:
        return self.params.scenario.n_devices

    def initial_state(self, ic: InitialCondition) -> State:
        """The state at t = 0 for batched initial conditions (UAVs full, H_i[0] = initial_hoe,
        or 0 for a device that starts at or above B^thr)."""
        e = self.params.energy
        dt = self.dtype
        device_battery = np.asarray(ic.device_battery, dtype=dt)
        n = device_battery.shape[0]
        hoe = np.where(device_battery >= e.device_threshold, 0.0, e.initial_hoe).astype(dt)
        return State(
            uav_xy=np.asarray(ic.uav_xy, dtype=dt).copy(),
            uav_battery=np.full((n, self.n_uavs), e.uav_battery_max, dtype=dt),
            device_xy=np.asarray(ic.device_xy, dtype=dt).copy(),
            device_battery=device_battery.copy(),
            hoe=hoe,
            t=np.zeros(n, dtype=np.int64),
        )

    def observation(self, state: State) -> np.ndarray:
        """Local states s_u = [x_u, y_u, H_1..H_I, B_1..B_I, B_u], (n, U, 2I+3), raw units."""
        return self.layout.build(state.uav_xy, state.hoe, state.device_battery,
                                               state.uav_battery, self.dtype)

    def similarity(self, state: State) -> np.ndarray:
        """Similarity matrix Z[t], (n, U, U), eq. (12)."""
        return ph.similarity(ph.pairwise_sq_dist(state.uav_xy), self.params.reward.similarity_rho2)

    def step(self, state: State, action: np.ndarray,
             drain: np.ndarray | None = None) -> tuple[State, SlotResult]:
        """Advance every environment by one slot.

        ``action`` (n, U, 3) = [speed m/s, heading rad, wet_raw]; it must be finite. Speed is
        clipped to [0, V_max]; C_u = 1 iff wet_raw >= 0. ``drain`` (n, I) mW*s: what each
        device consumes in the slot under ``dynamics`` (:mod:`uav_wet.sim.dynamics`); None,
        the paper's model, consumes nothing.
        """
        p = self.params
        s, ch, e, r, rules = p.scenario, p.channel, p.energy, p.reward, p.rules
        dt = self.dtype
        action = np.asarray(action, dtype=dt)
        speed_cmd = np.clip(action[..., 0], 0.0, s.max_speed)
        wet = (action[..., 2] >= 0).astype(dt)

        # Flight and boundary (P1a, P1e); PEN^1 from the commanded move.
        new_xy, out_of_area, flown = ph.move(state.uav_xy, speed_cmd, action[..., 1],
                                             s.slot_length, s.area, rules.boundary)

        # Harvesting, eqs. (1), (4), (5): received power summed over radiating UAVs.
        tx_xy = state.uav_xy if rules.wet_position == 'before_move' else new_xy
        gain = ph.channel_gain(tx_xy, state.device_xy, s.altitude, ch)  # (n, U, I)
        p_rx = ph.received_power(gain, wet, ch.tx_power)  # (n, U, I) W
        harvested = ph.harvested(self.curve, ph.sum_over_uavs(p_rx), s.slot_length)  # (n, I)
        individual = ph.harvested(self.curve, p_rx, s.slot_length)  # (n, U, I), for N_u only

        # Batteries, eqs. (3) and (6).
        used = ph.slot_energy(flown, wet, p.propulsion, ch.tx_power, s.slot_length)
        uav_battery = np.maximum(state.uav_battery - used, 0.0)
        device_battery = np.minimum(state.device_battery + harvested, e.device_battery_max)
        charged = device_battery  # what the reward counts: the energy the UAVs delivered
        if drain is not None:
            device_battery = np.clip(state.device_battery + harvested - drain, 0.0,
                                     e.device_battery_max).astype(dt, copy=False)

        # HoE, eq. (7).
        hoe = ph.hoe_update(state.hoe, device_battery, harvested, e.device_threshold,
                            self.expected_energy)

        # Reward, eqs. (9)-(11).
        if rules.unsatisfied_set == 'end_of_slot':
            unsatisfied = state.device_battery + harvested < e.device_threshold
        else:
            unsatisfied = state.device_battery < e.device_threshold
        n_u = ph.wet_weights(individual, harvested)
        r0 = ph.charge_reward(n_u, charged - state.device_battery, state.hoe,
                              unsatisfied, r.use_hoe) + r.xi2 * (uav_battery - e.uav_battery_min)
        sq_dist = ph.pairwise_sq_dist(new_xy)
        check = sq_dist if rules.collision_check == 'after_move' else \
            ph.pairwise_sq_dist(state.uav_xy)
        collision = ph.collisions(check, r.min_separation)
        penalty = ph.team_or_self_penalty(collision.astype(dt) + out_of_area.astype(dt),
                                          rules.penalty)
        reward = (r.xi0 * r0 - r.xi1 * penalty).astype(dt, copy=False)

        nxt = State(new_xy, uav_battery, state.device_xy, device_battery, hoe, state.t + 1)
        return nxt, SlotResult(harvested, wet, reward, penalty, collision, out_of_area, flown,
                               sq_dist)

    def check_transition(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray,
                         reward: np.ndarray, device_xy: np.ndarray, t: int) -> str | None:
        """:meth:`check_transitions` of one slot (arrays without the leading axis)."""
        return self.check_transitions(*(np.asarray(v)[None] for v in (
            obs, action, next_obs, reward, device_xy)), np.array([t]))[0]

    def check_transitions(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray,
                          reward: np.ndarray, device_xy: np.ndarray, t: np.ndarray
                          ) -> list[str | None]:
        """Whether recorded slots (``obs`` (n, U, M), ``action`` (n, U, 3) as applied,
        ``next_obs``, ``reward`` (n, U), ``device_xy`` (n, I, 2), slot indices ``t`` (n,)) are
        what this model does: None for a slot whose ``next_obs`` and ``reward`` :meth:`step`
        gives from its ``obs`` bit for bit, else what is wrong. The model is deterministic, so
        that a record from a world of these parameters always passes, and a forged or corrupted
        one only if it is a true transition (what a learner may take from its experience).
        Checked together (one vectorised step): ~10 us per slot for 64 slots."""
        dt = self.dtype
        arrays = {'obs': obs, 'action': action, 'next_obs': next_obs, 'reward': reward,
                  'device_xy': device_xy}
        arrays = {k: np.asarray(v, dt) for k, v in arrays.items()}
        n = arrays['obs'].shape[0]
        why: list[str | None] = [None] * n
        finite = {k: np.isfinite(v.reshape(n, -1)).all(axis=1) for k, v in arrays.items()}
        o, dev = arrays['obs'], arrays['device_xy']
        lay = self.layout
        agree = (o[:, :, lay.device_battery] == o[:, :1, lay.device_battery]).all(axis=(1, 2)) \
            & (o[:, :, lay.hoe] == o[:, :1, lay.hoe]).all(axis=(1, 2))
        ok = np.logical_and.reduce(list(finite.values())) & agree
        for j in range(n):
            bad = [k for k, f in finite.items() if not f[j]]
            if bad:
                why[j] = f'non-finite values in {", ".join(bad)}'
            elif not agree[j]:
                why[j] = "the UAVs' states disagree on the devices"
        safe = lambda v: np.where(ok.reshape((n,) + (1,) * (v.ndim - 1)), v, 0.0)  # noqa: E731
        state = lay.state(safe(o), safe(dev), np.asarray(t).reshape(n))
        nxt, res = self.step(state, safe(arrays['action']))
        same_state = (self.observation(nxt) == arrays['next_obs']).all(axis=(1, 2))
        same_reward = (res.reward == arrays['reward']).all(axis=1)
        for j in np.flatnonzero(ok):
            if not same_state[j]:
                why[j] = 'the next state is not what the model gives'
            elif not same_reward[j]:
                why[j] = 'the reward is not what the model gives'
        return why
