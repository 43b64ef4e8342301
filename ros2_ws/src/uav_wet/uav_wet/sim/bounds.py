"""What an episode allows at best: limits from the model alone, against which a figure is read.

For a scenario and an initial condition (a seed):

* **Slots to all satisfied, a lower bound.** A device harvests at most ``e_max`` per slot, what
  it gets with every UAV radiating from directly above it (the gain of eq. (1) is largest at
  d = h, and F of eq. (4) grows with the power), so device i needs at least
  ``ceil((B^thr - B_i[0]) / e_max)`` slots of harvest. It harvests nothing (F = 0 below P_sen)
  until some UAV is within ``reach``, the distance at which all U UAVs together would deliver
  P_sen, and a UAV flies at most ``V_max * theta`` per slot: the first slot device i can harvest
  in is ``ceil((d_i - reach) / (V_max theta))`` (d_i its distance to the nearest UAV at t = 0;
  one slot earlier with ``wet_position: after_move``). No episode satisfies every device before
  the largest of first slot + slots of harvest; above T none can within the episode.
* **UAV energy, a floor.** Every UAV flies every slot, and eq. (2)'s power is at least
  ``P_min = min_V P_pro(V)`` over [0, V_max] (the cheapest speed, not hovering): each UAV spends
  at least ``T * P_min * theta`` of its ``B_u^max - B_u^min``, the team also
  ``P_u * theta`` for each slot some UAV must radiate (at least the largest device's slots of
  harvest). A floor above ``B_u^max - B_u^min`` means no policy keeps the battery constraint.
* **An estimate with hovered charging** (not a bound): the simple way of counting, each
  device charged alone by one UAV hovering over it (``P_pro(0)``) for as many slots as its
  deficit needs at that rate, every other slot at the cheapest speed. Policies that charge on
  the move or several devices at once can do better.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from uav_wet.params import Params
from uav_wet.sim import physics as ph
from uav_wet.sim.model import initial_condition, InitialCondition


def cheapest_speed(params: Params, points: int = 4001) -> tuple[float, float]:
    """``(V, P_pro(V))`` with the least propulsion power over [0, V_max] (a fine grid, then
    golden-section refinement around its best point)."""
    prop, vmax = params.propulsion, float(params.scenario.max_speed)
    grid = np.linspace(0.0, vmax, points)
    power = ph.propulsion_power(grid, prop)
    k = int(np.argmin(power))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, points - 1)]
    g = (np.sqrt(5.0) - 1.0) / 2.0
    for _ in range(60):
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        if ph.propulsion_power(np.array(a), prop) <= ph.propulsion_power(np.array(b), prop):
            hi = b
        else:
            lo = a
    v = float((lo + hi) / 2.0)
    best = float(ph.propulsion_power(np.array(v), prop))
    if best > float(power[k]):  # the grid's point was the better one (an end of the range)
        v, best = float(grid[k]), float(power[k])
    return v, best


def _gain_at(params: Params, horizontal: np.ndarray) -> np.ndarray:
    """Eq. (1)'s gain at horizontal distances ``horizontal`` [m] (any shape)."""
    flat = np.asarray(horizontal, dtype=np.float64).reshape(-1)
    uav = np.zeros((1, 1, 2))
    dev = np.stack([flat, np.zeros_like(flat)], axis=1)[None]
    g = ph.channel_gain(uav, dev, params.scenario.altitude, params.channel)
    return g.reshape(np.shape(horizontal))


def reach(params: Params) -> float:
    """The horizontal distance [m] within which the U UAVs, radiating together from one point,
    deliver at least P_sen to a device (beyond it nothing is harvested); 0 when not even from
    overhead."""
    s, ch = params.scenario, params.channel
    p_sen = float(ph.dbm_to_w(params.harvester.sensitivity_dbm))
    total = s.n_uavs * ch.tx_power
    if total * float(_gain_at(params, np.array(0.0))) < p_sen:
        return 0.0
    lo, hi = 0.0, 1.0
    while total * float(_gain_at(params, np.array(hi))) >= p_sen:
        hi *= 2.0
        if hi > 1e7:
            return float('inf')
    for _ in range(80):  # the gain falls with distance
        mid = (lo + hi) / 2.0
        if total * float(_gain_at(params, np.array(mid))) >= p_sen:
            lo = mid
        else:
            hi = mid
    return lo


def harvest_per_slot(params: Params, uavs: int) -> float:
    """The most a device harvests in one slot [mW*s]: ``uavs`` UAVs radiating from above it."""
    curve = ph.HarvesterCurve(params.harvester)
    p = uavs * params.channel.tx_power * float(_gain_at(params, np.array(0.0)))
    return float(ph.harvested(curve, np.array([p]), params.scenario.slot_length)[0])


def _constants(params: Params) -> dict[str, float]:
    v_min, p_min = cheapest_speed(params)
    return {'v_min': v_min, 'p_min': p_min, 'reach': reach(params),
            'e_team': harvest_per_slot(params, params.scenario.n_uavs),
            'e_one': harvest_per_slot(params, 1),
            'hover': float(ph.propulsion_power(np.array(0.0), params.propulsion))}


def episode_bounds(params: Params, ic: InitialCondition,
                   constants: dict[str, float] | None = None) -> dict[str, Any]:
    """The limits of one episode from its initial condition (see the module docstring)."""
    c = constants or _constants(params)
    s, e = params.scenario, params.energy
    theta, T, U = float(s.slot_length), int(s.n_slots), int(s.n_uavs)
    deficit = np.maximum(e.device_threshold - np.asarray(ic.device_battery, dtype=np.float64),
                         0.0)
    e_team, e_one = c['e_team'], c['e_one']
    needy = deficit > 0
    if not needy.any():
        harvest = np.zeros(deficit.shape, dtype=np.int64)
        first = np.zeros(deficit.shape, dtype=np.int64)
        slots_lb: float = 0
    elif e_team <= 0:
        harvest = np.where(needy, np.iinfo(np.int64).max, 0)
        first = np.zeros(deficit.shape, dtype=np.int64)
        slots_lb = float('inf')
    else:
        harvest = np.ceil(deficit / e_team - 1e-12).astype(np.int64)
        d = np.linalg.norm(np.asarray(ic.device_xy)[:, None, :] - np.asarray(ic.uav_xy)[None],
                           axis=2).min(axis=1)
        step = float(s.max_speed) * theta
        gap = np.maximum(d - c['reach'], 0.0)
        first = (np.ceil(gap / step - 1e-12) if step > 0 else np.where(gap > 0, T + 1, 0))
        first = first.astype(np.int64)
        if params.rules.wet_position == 'after_move':
            first = np.maximum(first - 1, 0)
        slots_lb = int(np.max(np.where(needy, first + harvest, 0)))
    p_min = c['p_min']
    per_uav = T * p_min * theta
    radiate = int(harvest.max()) if needy.any() and e_team > 0 else 0
    team_floor = U * per_uav + radiate * params.channel.tx_power * theta
    available = float(e.uav_battery_max - e.uav_battery_min)
    hover = c['hover']
    alone = (np.ceil(deficit / e_one - 1e-12) if e_one > 0 else
             np.where(needy, T, 0)).astype(np.int64)
    hovered = team_floor + float(alone.sum()) * (hover - p_min) * theta
    return {
        'slots_to_all_satisfied_at_least': slots_lb if np.isfinite(slots_lb) else None,
        'all_satisfiable_within_T': bool(np.isfinite(slots_lb) and slots_lb <= T),
        'harvest_slots_at_least': [int(x) if x < np.iinfo(np.int64).max else None
                                   for x in harvest],
        'first_harvest_slot_at_least': [int(x) for x in first],
        'uav_energy_floor_ws': round(per_uav, 1),
        'team_energy_floor_ws': round(team_floor, 1),
        'uav_energy_available_ws': available,
        'battery_constraint_possible': bool(per_uav <= available),
        'team_energy_with_hovered_charging_ws': round(hovered, 1),
        'hovered_charging_fits': bool(hovered <= U * available),
    }


def scenario_limits(params: Params, constants: dict[str, float] | None = None) -> dict[str, Any]:
    """The constants the bounds rest on."""
    c = constants or _constants(params)
    return {'cheapest_speed_m_s': round(c['v_min'], 3), 'cheapest_power_w': round(c['p_min'], 2),
            'hover_power_w': round(c['hover'], 2), 'reach_m': round(c['reach'], 3),
            'harvest_per_slot_all_uavs_mws': round(c['e_team'], 4),
            'harvest_per_slot_one_uav_mws': round(c['e_one'], 4)}


def bounds(params: Params, episodes: int, seed: int) -> dict[str, Any]:
    """Per-episode bounds of seeds ``seed .. seed + episodes - 1`` and their summary."""
    c = _constants(params)
    per = [episode_bounds(params, initial_condition(params, seed + k), c)
           for k in range(episodes)]
    slots = [b['slots_to_all_satisfied_at_least'] for b in per]
    finite = np.array([x for x in slots if x is not None], dtype=np.float64)
    T = params.scenario.n_slots
    med = np.median(np.array([x if x is not None and x <= T else T + 1 for x in slots]))
    summary = {
        'episodes': episodes,
        'slots_to_all_satisfied_at_least_median': float(med),
        'slots_to_all_satisfied_at_least_max': float(finite.max()) if finite.size else None,
        'all_satisfiable_rate': float(np.mean([b['all_satisfiable_within_T'] for b in per])),
        'uav_energy_floor_ws': per[0]['uav_energy_floor_ws'],
        'uav_energy_available_ws': per[0]['uav_energy_available_ws'],
        'battery_constraint_possible': per[0]['battery_constraint_possible'],
        'team_energy_with_hovered_charging_ws_max': max(
            b['team_energy_with_hovered_charging_ws'] for b in per),
        'hovered_charging_fits_rate': float(np.mean([b['hovered_charging_fits'] for b in per])),
        **scenario_limits(params, c)}
    return {'episodes': [{'seed': seed + k, **b} for k, b in enumerate(per)],
            'summary': summary}
