"""The paper's system model as pure batched functions (arrays in, arrays out, no hidden state).

The environment dimension ``n`` comes first, then UAVs ``U`` and devices ``I``. Units follow
``docs/model.md``: m, m/s, rad, W, UAV energy W*s, device energy mW*s. Every function works
in the dtype of its inputs (float32 in the batched simulator, float64 in ``replay``).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from uav_wet.params import Channel, Harvester, Propulsion

MW_PER_W = 1000.0  # device energies are kept in mW*s (docs/model.md "Units")


def row_sum(x: np.ndarray) -> np.ndarray:
    """Sum over the last axis, shape ``x.shape[:-1]``; bools are counted.

    A matrix-vector product with ones: for the short last axes of this model (U, I <= tens) it is
    an order of magnitude faster than ``x.sum(axis=-1)``, which matters at 4096 environments.
    """
    if x.dtype == np.bool_:
        x = x.astype(np.float32)
    flat = x.reshape(-1, x.shape[-1])
    return (flat @ np.ones(x.shape[-1], dtype=x.dtype)).reshape(x.shape[:-1])


def dbm_to_w(dbm: np.ndarray | float) -> np.ndarray:
    """Power [W] from dBm."""
    return 10.0 ** ((np.asarray(dbm, dtype=np.float64) - 30.0) / 10.0)


def w_to_dbm(w: np.ndarray | float) -> np.ndarray:
    """Power [dBm] from W (``-inf`` for 0)."""
    with np.errstate(divide='ignore'):
        return 10.0 * np.log10(np.asarray(w, dtype=np.float64)) + 30.0


def propulsion_power(speed: np.ndarray, prop: Propulsion) -> np.ndarray:
    """Rotary-wing propulsion power [W], same shape as ``speed`` [m/s]. Eq. (2)."""
    v2 = speed * speed
    e02 = prop.induced_velocity ** 2
    blade = prop.blade_profile_power * (1.0 + 3.0 * v2 / prop.tip_speed ** 2)
    parasite = 0.5 * prop.fuselage_drag_ratio * prop.air_density * prop.rotor_solidity \
        * prop.rotor_disc_area * v2 * speed
    inner = np.sqrt(1.0 + v2 * v2 / (4.0 * e02 * e02)) - v2 / (2.0 * e02)
    induced = prop.induced_power * np.sqrt(np.maximum(inner, 0.0))
    return blade + parasite + induced


def slot_energy(speed: np.ndarray, wet: np.ndarray, prop: Propulsion, tx_power: float,
                slot_length: float) -> np.ndarray:
    """UAV energy [W*s] of one slot flown at ``speed`` [m/s] with WET ``wet`` (0/1), same
    shape: (P_pro(V) + C_u P_u) theta. Eq. (3)."""
    return (propulsion_power(speed, prop) + wet * tx_power) * slot_length


def _inv_pow(inv_d2: np.ndarray, inv_d: np.ndarray, alpha: float) -> np.ndarray:
    """d^-alpha from 1/d^2 and 1/d: products for the usual integer path-loss exponents
    (1..8), exp/log otherwise."""
    k = alpha
    if k == int(k) and 1 <= k <= 8:
        k = int(k)
        out = inv_d if k % 2 else None
        for _ in range(k // 2):
            out = inv_d2 if out is None else out * inv_d2
        return out
    return np.exp(alpha * np.log(inv_d))


def channel_gain(uav_xy: np.ndarray, device_xy: np.ndarray, altitude: float,
                 ch: Channel) -> np.ndarray:
    """Average air-to-ground power gain, (n, U, I), from ``uav_xy`` (n, U, 2) and
    ``device_xy`` (n, I, 2) in m. Eq. (1) with the Al-Hourani LoS probability.

    The elevation angle is taken in degrees, as Al-Hourani's a, b are fitted (docs/model.md).
    """
    d2 = _sq_dist(uav_xy, device_xy)
    d2 += altitude * altitude
    inv_d2 = np.reciprocal(d2, out=d2)
    inv_d = np.sqrt(inv_d2)
    # P_LoS = 1 / (1 + a exp(-b beta + a b)), beta = (180 / pi) asin(h / d) in degrees
    e = np.arcsin(altitude * inv_d)
    e *= -ch.los_b * 180.0 / np.pi
    e += ch.los_a * ch.los_b
    np.exp(e, out=e)
    e *= ch.los_a
    e += 1.0
    p_los = np.reciprocal(e, out=e)
    g_los = _inv_pow(inv_d2, inv_d, ch.pathloss_exp_los)  # d^-alpha_L
    g_nlos = _inv_pow(inv_d2, inv_d, ch.pathloss_exp_nlos)  # d^-alpha_N
    g0 = 10.0 ** (ch.ref_gain_db / 10.0)
    out = g_los - g_nlos
    out *= p_los
    out += g_nlos
    out *= g0
    return out.astype(uav_xy.dtype, copy=False)


def received_power(gain: np.ndarray, wet: np.ndarray, tx_power: float) -> np.ndarray:
    """Power [W] (n, U, I) each UAV delivers to each device: P_u C_u G_i^u, from ``gain``
    (n, U, I) and WET ``wet`` (n, U) 0/1. Eq. (5)'s summand."""
    return (tx_power * wet)[:, :, None] * gain


def harvested(curve: HarvesterCurve, power: np.ndarray, slot_length: float) -> np.ndarray:
    """Energy [mW*s] a device harvests in one slot from received ``power`` [W] (any shape):
    F(p) theta, stored in mW*s. Eqs. (4), (5)."""
    return curve(power) * (slot_length * MW_PER_W)


def los_probability(distance: np.ndarray, altitude: float, ch: Channel) -> np.ndarray:
    """P_LoS for 3-D distances [m] (any shape); the same expression as in :func:`channel_gain`."""
    beta_deg = np.degrees(np.arcsin(altitude / distance))
    return 1.0 / (1.0 + ch.los_a * np.exp(-ch.los_b * (beta_deg - ch.los_a)))


class HarvesterCurve:
    """The harvester's DC-power function F of eq. (4), tabulated once.

    f is the piecewise-linear interpolation, in linear W, through the datapoints
    (p_k, efficiency_k * p_k) (Alevizos & Bletsas 2018, paper ref. 24). F(p) = 0 below P_sen,
    f(p) in [P_sen, P_sat), f(P_sat) at and above P_sat.
    """

    def __init__(self, harv: Harvester):
        xp = dbm_to_w(harv.curve_dbm)
        fp = xp * np.asarray(harv.curve_efficiency)
        self.p_sen = float(dbm_to_w(harv.sensitivity_dbm))
        self.p_sat = float(dbm_to_w(harv.saturation_dbm))
        f_sen = float(np.interp(self.p_sen, xp, fp))
        f_sat = float(np.interp(self.p_sat, xp, fp))
        inside = (xp > self.p_sen) & (xp < self.p_sat)
        self.knots = np.concatenate([[self.p_sen], xp[inside], [self.p_sat]])
        self.values = np.concatenate([[f_sen], fp[inside], [f_sat]])

    def __call__(self, p: np.ndarray) -> np.ndarray:
        """DC power [W] for received RF power ``p`` [W] (any shape, dtype kept)."""
        # np.interp clamps at both ends: above P_sat it returns f(P_sat) (saturation region).
        out = np.interp(p, self.knots, self.values)
        out[p < self.p_sen] = 0.0  # below sensitivity nothing is harvested
        return out.astype(p.dtype, copy=False)


def move(uav_xy: np.ndarray, speed: np.ndarray, heading: np.ndarray, slot_length: float,
         area: tuple[float, float], boundary: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One slot of flight. ``uav_xy`` (n, U, 2) m, ``speed`` (n, U) m/s (already within
    [0, V_max]), ``heading`` (n, U) rad.

    Returns ``(new_xy (n, U, 2), out_of_area (n, U) bool, flown_speed (n, U) m/s)``. A commanded
    move that leaves [0, W] x [0, L] sets PEN^1 (eq. 11) and is clipped onto the border
    (``boundary='clip'``) or not flown (``'stay'``). The flown speed ||q[t+1] - q[t]|| / theta
    drives the propulsion power (eq. 2).
    """
    step = speed * slot_length
    target = np.empty_like(uav_xy)
    target[..., 0] = uav_xy[..., 0] + step * np.cos(heading)
    target[..., 1] = uav_xy[..., 1] + step * np.sin(heading)
    w, l_ = area
    out = (target[..., 0] < 0) | (target[..., 0] > w) | (target[..., 1] < 0) | \
        (target[..., 1] > l_)
    if boundary == 'clip':
        np.clip(target[..., 0], 0.0, w, out=target[..., 0])
        np.clip(target[..., 1], 0.0, l_, out=target[..., 1])
    else:  # 'stay'
        target = np.where(out[..., None], uav_xy, target)
    delta = target - uav_xy
    flown = np.sqrt(np.einsum('nuk,nuk->nu', delta, delta)) / slot_length
    return target, out, flown


def _sq_dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared horizontal distances, (n, A, B), between points ``a`` (n, A, 2) and ``b`` (n, B, 2).

    Computed with the environment axis innermost, where broadcasting runs over long contiguous
    rows (several times faster than broadcasting over the short A, B axes), then laid out
    environment-first.
    """
    at = np.ascontiguousarray(a.transpose(2, 1, 0))  # (2, A, n)
    bt = np.ascontiguousarray(b.transpose(2, 1, 0))  # (2, B, n)
    dx = at[0][:, None, :] - bt[0][None, :, :]
    dy = at[1][:, None, :] - bt[1][None, :, :]
    dx *= dx
    dy *= dy
    dx += dy
    return np.ascontiguousarray(dx.transpose(2, 0, 1))


def pairwise_sq_dist(xy: np.ndarray) -> np.ndarray:
    """Squared horizontal distances between UAVs, (n, U, U) m^2, from ``xy`` (n, U, 2)."""
    return _sq_dist(xy, xy)


def collisions(sq_dist: np.ndarray, d_min: float) -> np.ndarray:
    """PEN^0 of eq. (11): (n, U) bool, true where another UAV is closer than ``d_min`` m.

    ``sq_dist`` (n, U, U) from :func:`pairwise_sq_dist`.
    """
    close = sq_dist < d_min * d_min
    u = sq_dist.shape[1]
    close[:, np.arange(u), np.arange(u)] = False
    return row_sum(close) > 0


def similarity(sq_dist: np.ndarray, rho2: float) -> np.ndarray:
    """Similarity matrix Z of eq. (12), (n, U, U), from ``sq_dist`` (n, U, U) of
    :func:`pairwise_sq_dist`: z_uv = exp(-||q_u - q_v||^2 / (2 rho^2)) off the diagonal and
    z_uu = sum_{v != u} z_uv (the degree)."""
    z = np.exp(sq_dist * (-0.5 / rho2))
    u = sq_dist.shape[1]
    idx = np.arange(u)
    z[:, idx, idx] = 0.0
    z[:, idx, idx] = row_sum(z)
    return z


def sum_over_uavs(x: np.ndarray) -> np.ndarray:
    """Sum over axis 1 of (n, U, ...) as U - 1 contiguous adds (much faster than a strided
    reduction for the small U of this model)."""
    out = x[:, 0].copy()
    for k in range(1, x.shape[1]):
        out += x[:, k]
    return out


def wet_weights(e_individual: np.ndarray, e_har: np.ndarray) -> np.ndarray:
    """Effective WET weight N_u, (n, U) (eq. 10's text).

    ``e_individual`` (n, U, I) is F(P_u C_u G_i^u) theta, ``e_har`` (n, I) is E_i^har; w_i^u is
    their ratio (0 where E_i^har = 0), w_u = sum_i w_i^u, N_u = w_u / sum_u' w_u' (0 if that is 0).
    """
    inv = np.zeros_like(e_har)
    np.divide(1.0, e_har, out=inv, where=e_har > 0)
    w = np.einsum('nui,ni->nu', e_individual, inv)
    tot = row_sum(w)[:, None]
    return w / np.where(tot > 0, tot, np.inf)


def hoe_update(hoe: np.ndarray, battery_next: np.ndarray, e_har: np.ndarray, threshold: float,
               expected: float) -> np.ndarray:
    """H_i[t+1], (n, I), eq. (7): 0 once B_i[t+1] >= B^thr; else max(H - 1, 1) when the slot
    delivered at least E^exp, else H + 1."""
    fed = np.maximum(hoe - 1.0, 1.0)
    starved = hoe + 1.0
    return np.where(battery_next >= threshold, 0.0,
                    np.where(e_har >= expected, fed, starved)).astype(hoe.dtype, copy=False)


def charge_reward(n_u: np.ndarray, gain: np.ndarray, hoe: np.ndarray, unsatisfied: np.ndarray,
                  use_hoe: bool) -> np.ndarray:
    """The charging term of r_u0, (n, U), eq. (10) (``use_hoe=False``: the MAGRL-HoE form).

    ``n_u`` (n, U); ``gain`` (n, I) = B_i[t+1] - B_i[t] mW*s; ``hoe`` (n, I) = H_i[t];
    ``unsatisfied`` (n, I) bool = membership of I_l[t].
    """
    m = unsatisfied.astype(gain.dtype)
    count = row_sum(m)
    if use_hoe:
        mh = m * hoe
        num = row_sum(mh * gain)
        den = 1.0 + count * row_sum(mh)
    else:
        num = row_sum(m * gain)
        den = 1.0 + count
    return n_u * (num / den)[:, None]


def team_or_self_penalty(pen: np.ndarray, mode: str) -> np.ndarray:
    """r_u1 of eq. (11), (n, U) from the per-UAV flag count ``pen`` (n, U) = PEN^0 + PEN^1:
    the team sum for every UAV (``'team'``, as printed) or the UAV's own flags (``'self'``)."""
    if mode == 'team':
        return np.broadcast_to(row_sum(pen)[:, None], pen.shape).copy()
    return pen.copy()


# -- model facts derived from the parameters (used by baselines, actors, plots, markers) -----
def min_power_speed(params: Any, n_grid: int = 20001) -> tuple[float, float]:
    """The speed in [0, V_max] with the least propulsion power, eq. (2), on a fine grid.

    Returns ``(speed m/s, power W)``. For a rotary-wing UAV this lies well above 0: loitering
    costs less than hovering (preset A: 10.21 m/s and 126.0 W against 168.5 W hovering; preset
    B: the minimum lies beyond V_max = 20 m/s, so V_max itself).
    """
    v = np.linspace(0.0, params.scenario.max_speed, n_grid)
    p = propulsion_power(v, params.propulsion)
    k = int(np.argmin(p))
    return float(v[k]), float(p[k])


def charging_radius(params: Any, n_uavs: int = 1) -> float:
    """Horizontal distance [m] within which ``n_uavs`` co-located radiating UAVs deliver at
    least the harvester sensitivity P_sen to a device (eqs. 1, 4); 0 if not even overhead.

    docs/model.md's check numbers (preset A): 6.62 m for one UAV, 8.06 m for two.
    """
    s, ch = params.scenario, params.channel
    p_sen = float(dbm_to_w(params.harvester.sensitivity_dbm))

    def power(r: float) -> float:
        g = channel_gain(np.array([[[r, 0.0]]]), np.zeros((1, 1, 2)), s.altitude, ch)
        return n_uavs * ch.tx_power * float(g[0, 0, 0])

    if power(0.0) < p_sen:
        return 0.0
    lo, hi = 0.0, 1.0
    while power(hi) >= p_sen:  # the gain falls monotonically with distance
        lo, hi = hi, 2.0 * hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if power(mid) >= p_sen else (lo, mid)
    return lo
