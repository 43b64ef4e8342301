"""Macro actions ("options") of one slot: fly to a device, or loiter; WET on or off.

The route planner (:mod:`uav_wet.act.planner`) and the device-choice actor
(:mod:`uav_wet.act.choice_actor`) act through the same small set of primitives, so that every
planner action is exactly one option and an actor that imitates the planner's choice can
reproduce it bit for bit. For UAV u in slot t the options are, per target j in 0..I:

* j < I, *fly to device j*: heading straight at q_j, speed min(V_max, d_uj / theta), so that the
  UAV stops over the device instead of overshooting it (speed 0 when it is already there: it
  hovers);
* j = I, *loiter*: fly at the minimum-power speed V* (:class:`uav_wet.sim.slots.SlotFacts`) on a
  circular orbit around the area's centre, reaching it radially first. Stateless (the heading
  follows from the position alone) and the cheapest flight there is: every loiter slot flies
  exactly V* theta metres. UAV k has its own orbit, radius R_k from R_0 = min(W, L) / 4 to
  R_{U-1} = 0.45 min(W, L) evenly (one orbit: R_0), so that loitering UAVs never come within
  d_min of each other (eq. P1d) once on their orbits.

each with WET off (c = 0) or on (c = 1): option index o = 2 j + c, 2 (I + 1) options in all. The
environment action is [speed, heading, +1 if c else -1], so ``wet_raw >= 0`` iff c = 1.

Everything here is numpy (the deployed actor and the ROS agent never import torch).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from uav_wet.sim.slots import border_distance, SlotFacts, stop_speed


@dataclass(frozen=True)
class OptionSpace:
    """The constants that turn an option into an environment action (recorded in policy files,
    so that a deployed actor acts exactly as in training)."""

    max_speed: float  # V_max m/s
    slot_length: float  # theta s
    area: tuple[float, float]  # [W, L] m
    loiter_speed: float  # V* m/s, the minimum-power speed
    orbit_radius: float  # R_0 m, the first UAV's loiter orbit
    orbit_radius_max: float  # R_{U-1} m, the last UAV's
    n_uavs: int  # U, over which the orbits spread

    @classmethod
    def from_params(cls, params: Any, facts: SlotFacts | None = None) -> OptionSpace:
        s = params.scenario
        facts = SlotFacts.of(params) if facts is None else facts
        return cls(max_speed=facts.max_speed, slot_length=facts.slot_length,
                   area=(float(s.area[0]), float(s.area[1])), loiter_speed=facts.loiter_speed,
                   orbit_radius=0.25 * float(min(s.area)),
                   orbit_radius_max=0.45 * float(min(s.area)), n_uavs=int(s.n_uavs))

    def orbits(self, n_uavs: int) -> np.ndarray:
        """The loiter orbit radius of each of ``n_uavs`` UAVs (U,) m."""
        if n_uavs <= 1:
            return np.full(max(n_uavs, 1), self.orbit_radius)
        return np.linspace(self.orbit_radius, self.orbit_radius_max, n_uavs)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> OptionSpace:
        d = dict(d)
        d['area'] = tuple(float(v) for v in d['area'])
        return cls(**d)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d['area'] = list(self.area)
        return d


def n_options(n_devices: int) -> int:
    """2 (I + 1): every device and the loiter target, each with WET off and on."""
    return 2 * (n_devices + 1)


def loiter_motion(uav_xy: np.ndarray, space: OptionSpace, uavs: np.ndarray | None = None,
                  n_team: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Speed and heading (n, U) of the loiter option for UAV positions ``uav_xy`` (n, U, 2)
    (or of the UAVs numbered ``uavs`` (U',) of a team of ``n_team`` UAVs, by default the
    option space's U, for positions (n, U', 2)).

    The end point lies on UAV k's orbit (radius R_k about the centre, counter-clockwise) at
    distance V* theta from the UAV where such a point exists; otherwise the UAV flies radially
    toward the orbit. The speed is shortened only where the area's border would cut the flight
    short.
    """
    xy = np.asarray(uav_xy, dtype=np.float64)
    c = 0.5 * np.asarray(space.area, dtype=np.float64)
    step = space.loiter_speed * space.slot_length
    team = space.n_uavs if n_team is None else int(n_team)
    r0 = space.orbits(team)[uavs] if uavs is not None else space.orbits(xy.shape[-2])
    v = xy - c
    r = np.hypot(v[..., 0], v[..., 1])
    safe_r = np.maximum(r, 1e-9)
    ux, uy = v[..., 0] / safe_r, v[..., 1] / safe_r
    ux = np.where(r > 1e-9, ux, 1.0)
    uy = np.where(r > 1e-9, uy, 0.0)
    # Radial flight (toward the orbit) where the orbit is out of reach in one step.
    inward = r > r0
    rad_h = np.arctan2(np.where(inward, -uy, uy), np.where(inward, -ux, ux))
    # Otherwise the counter-clockwise intersection of circle(c, R0) and circle(xy, step):
    # along the radial unit u at distance a from xy, then h along the tangent (-u_y, u_x).
    a = (r * r + step * step - r0 * r0) / (2.0 * safe_r)  # signed, toward the centre when > 0
    h2 = step * step - a * a
    on = (np.abs(r - r0) < step) & (h2 >= 0.0) & (r > 1e-9)
    h = np.sqrt(np.maximum(h2, 0.0))
    dx = -a * ux - h * uy
    dy = -a * uy + h * ux
    heading = np.where(on, np.arctan2(dy, dx), rad_h)
    speed = np.where(on, space.loiter_speed,
                     np.minimum(space.loiter_speed, np.abs(r - r0) / space.slot_length))
    # Never command a move that leaves the area (PEN^1).
    reach = border_distance(xy, heading, space.area)
    speed = np.minimum(speed, 0.999999 * reach / space.slot_length)
    return speed, heading


def target_motion(uav_xy: np.ndarray, device_xy: np.ndarray,
                  space: OptionSpace) -> tuple[np.ndarray, np.ndarray]:
    """Speed and heading (n, U, I + 1) of every target for UAVs ``uav_xy`` (n, U, 2) and devices
    ``device_xy`` (n, I, 2): fly to device j (j < I), loiter (j = I)."""
    xy = np.asarray(uav_xy, dtype=np.float64)
    dev = np.asarray(device_xy, dtype=np.float64)
    delta = dev[:, None, :, :] - xy[:, :, None, :]  # (n, U, I, 2)
    dist = np.hypot(delta[..., 0], delta[..., 1])
    heading = np.where(dist > 0.0, np.arctan2(delta[..., 1], delta[..., 0]), 0.0)
    speed = stop_speed(dist, space.max_speed, space.slot_length)
    ls, lh = loiter_motion(xy, space)
    return (np.concatenate([speed, ls[..., None]], axis=-1),
            np.concatenate([heading, lh[..., None]], axis=-1))


def option_env_action(option: np.ndarray, uav_xy: np.ndarray, device_xy: np.ndarray,
                      space: OptionSpace, uavs: np.ndarray | None = None,
                      n_team: int | None = None) -> np.ndarray:
    """Environment actions (n, U, 3) [speed, heading, wet_raw +-1] of option indices ``option``
    (n, U) in 0..2I+1 (o = 2 j + c); with ``uavs`` (U',) the UAVs' numbers for ``option``
    (n, U') and ``uav_xy`` (n, U', 2) (one UAV's decision) in a team of ``n_team`` UAVs (by
    default the option space's U; a policy trained for another team size passes the team's)."""
    option = np.asarray(option, dtype=np.int64)
    xy = np.asarray(uav_xy, dtype=np.float64)
    dev = np.asarray(device_xy, dtype=np.float64)
    i = dev.shape[1]
    j, c = option // 2, option % 2
    # Only the chosen targets' motions: the same arithmetic as target_motion, element by element.
    goal = np.take_along_axis(dev[:, None, :, :], np.minimum(j, i - 1)[..., None, None],
                              axis=2)[..., 0, :] if i else np.zeros_like(xy)
    delta = goal - xy
    dist = np.hypot(delta[..., 0], delta[..., 1])
    heading = np.where(dist > 0.0, np.arctan2(delta[..., 1], delta[..., 0]), 0.0)
    speed = stop_speed(dist, space.max_speed, space.slot_length)
    loiter = j >= i
    if loiter.any():
        ls, lh = loiter_motion(xy, space, uavs, n_team)
        speed = np.where(loiter, ls, speed)
        heading = np.where(loiter, lh, heading)
    out = np.empty(option.shape + (3,))
    out[..., 0] = speed
    out[..., 1] = heading
    out[..., 2] = np.where(c == 1, 1.0, -1.0)
    return out


def all_option_actions(uav_xy: np.ndarray, device_xy: np.ndarray,
                       space: OptionSpace) -> np.ndarray:
    """Environment actions (n, U, 2 (I + 1), 3) of every option (o = 2 j + c)."""
    speed, heading = target_motion(uav_xy, device_xy, space)
    n, u, k = speed.shape
    out = np.empty((n, u, k, 2, 3))
    out[..., 0] = speed[..., None]
    out[..., 1] = heading[..., None]
    out[..., 0, 2] = -1.0
    out[..., 1, 2] = 1.0
    return out.reshape(n, u, 2 * k, 3)


__all__ = ['OptionSpace', 'all_option_actions', 'loiter_motion', 'n_options', 'option_env_action',
           'target_motion']

