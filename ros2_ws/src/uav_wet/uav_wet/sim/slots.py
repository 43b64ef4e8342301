"""What one slot allows and costs: the arithmetic the policies plan with, derived from the
model's own functions (:mod:`uav_wet.sim.physics`, the same ones :meth:`Model.step` calls, in
the same order), so that a model change reaches every policy from here.

:class:`SlotFacts` holds the scenario's constants of one slot (the longest flight, the
minimum-power speed, one UAV's charge per slot and charging disc) and the predictions a policy
makes of a slot before anyone moves (energy used, energy harvested, whether WET reaches an
unsatisfied device). The baselines, the options of the choice actor and the planner, the
planner's route timing and the choice actor's features all take them from here.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from uav_wet.sim import physics as ph


def stop_speed(distance: np.ndarray, max_speed: float, slot_length: float) -> np.ndarray:
    """The speed [m/s] that ends the slot over a point ``distance`` m away, or as close as V_max
    allows: min(V_max, d / theta) (a UAV stops over a device instead of overshooting it)."""
    return np.minimum(max_speed, distance / slot_length)


def border_distance(xy: np.ndarray, heading: np.ndarray, area: tuple[float, float] | np.ndarray,
                    margin: float = 0.0) -> np.ndarray:
    """Distance [m] from ``xy`` (..., 2) along ``heading`` (...) to the border of the area
    [0, W] x [0, L], less ``margin`` (never below 0): how far a UAV can fly straight without
    leaving it (PEN^1)."""
    out = np.full(np.shape(heading), np.inf)
    for k, trig in enumerate((np.cos(heading), np.sin(heading))):
        with np.errstate(divide='ignore', invalid='ignore'):
            up = (area[k] - xy[..., k]) / trig
            down = -xy[..., k] / trig
        out = np.minimum(out, np.where(trig > 1e-12, up, np.where(trig < -1e-12, down, np.inf)))
    return np.maximum(out - margin, 0.0)


@dataclass(frozen=True)
class SlotFacts:
    """One slot of a scenario, as the policies need it (see the module docstring)."""

    slot_length: float  # theta s
    max_speed: float  # V_max m/s
    loiter_speed: float  # V* m/s, the speed of least propulsion power, eq. (2)
    loiter_power: float  # P(V*) W
    hover_power: float  # P(0) W
    tx_power: float  # P_u W
    p_sen: float  # harvester sensitivity W, eq. (4)
    charge_per_slot: float  # e1 mW*s: one UAV hovering overhead with WET on, one slot
    charging_radius: float  # m: one radiating UAV delivers >= P_sen within it
    params: Any  # the Params these come from (channel, harvester, propulsion, rules)

    @classmethod
    def of(cls, params: Any) -> SlotFacts:
        s, ch = params.scenario, params.channel
        v_star, p_star = ph.min_power_speed(params)
        gain = ph.channel_gain(np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), s.altitude, ch)
        e1 = float(ph.HarvesterCurve(params.harvester)(ch.tx_power * gain)[0, 0, 0]) * \
            s.slot_length * ph.MW_PER_W
        return cls(slot_length=float(s.slot_length), max_speed=float(s.max_speed),
                   loiter_speed=v_star, loiter_power=p_star,
                   hover_power=float(ph.propulsion_power(np.float64(0.0), params.propulsion)),
                   tx_power=float(ch.tx_power),
                   p_sen=float(ph.dbm_to_w(params.harvester.sensitivity_dbm)),
                   charge_per_slot=e1, charging_radius=ph.charging_radius(params),
                   params=params)

    @property
    def max_step(self) -> float:
        """V_max theta: the longest flight of one slot [m]."""
        return self.max_speed * self.slot_length

    def stop_speed(self, distance: np.ndarray) -> np.ndarray:
        """:func:`stop_speed` with this scenario's V_max and theta."""
        return stop_speed(distance, self.max_speed, self.slot_length)

    def flight_slots(self, distance: np.ndarray) -> np.ndarray:
        """Slots (int) to fly ``distance`` m at V_max: ceil(d / (V_max theta)), 0 when there."""
        d = np.asarray(distance)
        return np.where(d > 1e-9, np.ceil(d / self.max_step - 1e-9), 0).astype(np.int64)

    def charge_slots(self, deficit: np.ndarray) -> np.ndarray:
        """Slots (int, >= 1) one UAV overhead needs to bring ``deficit`` mW*s into a device."""
        return np.maximum(np.ceil(np.asarray(deficit) / self.charge_per_slot - 1e-9),
                          1).astype(np.int64)

    def energy(self, speed: np.ndarray, wet: np.ndarray) -> np.ndarray:
        """UAV energy [W*s] of a slot flown at ``speed`` with WET ``wet`` (0/1): eq. (3)'s
        (P_pro(V) + C_u P_u) theta, as :meth:`Model.step` takes it."""
        return ph.slot_energy(speed, wet, self.params.propulsion, self.tx_power,
                              self.slot_length)

    def harvest(self, uav_xy: np.ndarray, device_xy: np.ndarray, wet: np.ndarray) -> np.ndarray:
        """E_i^har [mW*s] (n, I) of a slot in which the UAVs at ``uav_xy`` (n, U, 2), where they
        radiate from, have WET ``wet`` (n, U) (eqs. 1, 4, 5, as :meth:`Model.step`)."""
        p = self.params
        gain = ph.channel_gain(uav_xy, device_xy, p.scenario.altitude, p.channel)
        p_rx = ph.received_power(gain, wet.astype(gain.dtype), p.channel.tx_power)
        return ph.harvested(ph.HarvesterCurve(p.harvester), ph.sum_over_uavs(p_rx),
                            self.slot_length)

    def wet_useful(self, uav_xy: np.ndarray, device_xy: np.ndarray,
                   unsatisfied: np.ndarray) -> np.ndarray:
        """(n, U) bool: the UAV alone delivers at least P_sen from ``uav_xy`` (n, U, 2) to some
        device with ``unsatisfied`` (n, I)."""
        p = self.params
        gain = ph.channel_gain(np.asarray(uav_xy, dtype=np.float64),
                               np.asarray(device_xy, dtype=np.float64), p.scenario.altitude,
                               p.channel)
        return ((self.tx_power * gain >= self.p_sen) & unsatisfied[:, None, :]).any(axis=2)

    def reserve(self, slots_left: np.ndarray) -> np.ndarray:
        """The least UAV energy [W*s] that flying out ``slots_left`` slots takes: each at V*."""
        return np.maximum(slots_left, 0.0) * self.loiter_power * self.slot_length


def heading_wrap(heading: np.ndarray) -> np.ndarray:
    """Headings wrapped into [-pi, pi)."""
    return np.mod(heading + math.pi, 2.0 * math.pi) - math.pi


__all__ = ['SlotFacts', 'border_distance', 'heading_wrap', 'stop_speed']
