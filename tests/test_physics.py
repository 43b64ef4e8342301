"""The physics functions against docs/model.md's check numbers and hand-computed cases."""
import math

import numpy as np
import pytest

from uav_wet.params import Params
from uav_wet.sim import physics as ph

P = Params()


def test_propulsion_reference_numbers():
    v = np.linspace(0.0, 20.0, 20001)
    p = ph.propulsion_power(v, P.propulsion)
    assert p[0] == pytest.approx(168.49, abs=0.01)  # hover
    assert p.min() == pytest.approx(126.0, abs=0.05)
    assert v[p.argmin()] == pytest.approx(10.21, abs=0.01)
    assert p[-1] == pytest.approx(178.3, abs=0.05)


def test_propulsion_matches_eq2_by_hand():
    pr = P.propulsion
    v = 7.0
    by_hand = (pr.blade_profile_power * (1 + 3 * v**2 / pr.tip_speed**2)
               + 0.5 * pr.fuselage_drag_ratio * pr.air_density * pr.rotor_solidity
               * pr.rotor_disc_area * v**3
               + pr.induced_power * math.sqrt(math.sqrt(1 + v**4 / (4 * pr.induced_velocity**4))
                                              - v**2 / (2 * pr.induced_velocity**2)))
    assert ph.propulsion_power(np.array(v), pr) == pytest.approx(by_hand, rel=1e-12)


def _gain(dist_h: float) -> float:
    return float(ph.channel_gain(np.array([[[dist_h, 0.0]]]), np.zeros((1, 1, 2)), 5.0,
                                 P.channel)[0, 0, 0])


def test_overhead_channel_and_harvest():
    assert ph.los_probability(np.array(5.0), 5.0, P.channel) == pytest.approx(0.998, abs=5e-4)
    g = _gain(0.0)
    assert ph.w_to_dbm(g) == pytest.approx(-0.98, abs=0.01)
    curve = ph.HarvesterCurve(P.harvester)
    per_slot = curve(np.array([g]))[0] * 7.0 * ph.MW_PER_W
    assert per_slot == pytest.approx(3.01, abs=0.01)


def test_channel_gain_by_hand_eq1():
    d = math.hypot(30.0, 5.0)
    beta = math.degrees(math.asin(5.0 / d))
    c = P.channel
    plos = 1 / (1 + c.los_a * math.exp(-c.los_b * beta + c.los_a * c.los_b))
    g0 = 10 ** (c.ref_gain_db / 10)
    by_hand = plos * g0 * d ** -c.pathloss_exp_los + (1 - plos) * g0 * d ** -c.pathloss_exp_nlos
    assert _gain(30.0) == pytest.approx(by_hand, rel=1e-10)


def test_charging_radius_one_and_two_uavs():
    r = np.linspace(0.0, 10.0, 100001)
    xy = np.stack([r, np.zeros_like(r)], -1)[:, None, :]
    g = ph.channel_gain(xy, np.zeros((len(r), 1, 2)), 5.0, P.channel)[:, 0, 0]
    p_sen = ph.dbm_to_w(-10.0)
    assert r[g >= p_sen].max() == pytest.approx(6.62, abs=0.01)
    assert r[2 * g >= p_sen].max() == pytest.approx(8.06, abs=0.01)


@pytest.mark.parametrize('dbm, expected_w', [
    (-10.5, 0.0),  # below sensitivity: region 1
    (-10.0, 0.0340 * 1e-4),  # at P_sen: f(P_sen)
    (-0.5, None),  # inside: linear interpolation in W between -1 and 0 dBm
    (7.0, 0.5722 * ph.dbm_to_w(7.0)),  # at P_sat: f(P_sat)
    (12.0, 0.5722 * ph.dbm_to_w(7.0)),  # above: saturated
])
def test_harvester_three_regions(dbm, expected_w):
    curve = ph.HarvesterCurve(P.harvester)
    p = ph.dbm_to_w(dbm)
    if expected_w is None:
        x0, x1 = ph.dbm_to_w(-1.0), ph.dbm_to_w(0.0)
        f0, f1 = 0.5395 * x0, 0.5280 * x1
        expected_w = f0 + (p - x0) / (x1 - x0) * (f1 - f0)
    assert curve(np.array([p]))[0] == pytest.approx(expected_w, rel=1e-9, abs=1e-15)


def test_move_clip_and_stay():
    xy = np.array([[[195.0, 100.0], [50.0, 50.0]]])
    speed = np.array([[1.0, 1.0]])
    heading = np.array([[0.0, math.pi / 2]])
    new, out, flown = ph.move(xy, speed, heading, 7.0, (200.0, 200.0), 'clip')
    np.testing.assert_allclose(new, [[[200.0, 100.0], [50.0, 57.0]]], atol=1e-12)
    np.testing.assert_array_equal(out, [[True, False]])
    np.testing.assert_allclose(flown, [[5.0 / 7.0, 1.0]])
    new, out, flown = ph.move(xy, speed, heading, 7.0, (200.0, 200.0), 'stay')
    np.testing.assert_allclose(new, [[[195.0, 100.0], [50.0, 57.0]]], atol=1e-12)
    np.testing.assert_allclose(flown, [[0.0, 1.0]])


def test_collisions_and_similarity():
    xy = np.array([[[0.0, 0.0], [3.0, 4.0], [100.0, 0.0]]])  # 5 m apart exactly, third far
    d2 = ph.pairwise_sq_dist(xy)
    np.testing.assert_array_equal(ph.collisions(d2, 5.0), [[False, False, False]])
    np.testing.assert_array_equal(ph.collisions(d2, 5.01), [[True, True, False]])
    z = ph.similarity(d2, 100.0)
    assert z[0, 0, 1] == pytest.approx(math.exp(-25 / 200))
    assert z[0, 0, 2] == pytest.approx(math.exp(-10000 / 200))
    np.testing.assert_allclose(np.diagonal(z[0]), z[0].sum(axis=1) - np.diagonal(z[0]))
    np.testing.assert_allclose(z, np.swapaxes(z, 1, 2))


def test_wet_weights_zero_harvest_and_split():
    e_ind = np.array([[[0.0, 1.0], [0.0, 3.0]]])  # device 0 harvests nothing
    e_har = np.array([[0.0, 2.0]])
    n_u = ph.wet_weights(e_ind, e_har)
    np.testing.assert_allclose(n_u, [[0.25, 0.75]])
    zero = ph.wet_weights(np.zeros((1, 2, 2)), np.zeros((1, 2)))
    np.testing.assert_array_equal(zero, [[0.0, 0.0]])


@pytest.mark.parametrize('hoe, battery_next, e_har, expected', [
    (3.0, 12.0, 5.0, 0.0),  # satisfied: 0
    (3.0, 8.0, 0.2, 2.0),  # fed at least E^exp: H - 1
    (1.0, 8.0, 0.2, 1.0),  # ... but not below 1
    (3.0, 8.0, 0.05, 4.0),  # starved: H + 1
    (3.0, 8.0, 0.1, 2.0),  # exactly E^exp counts as fed
])
def test_hoe_branches(hoe, battery_next, e_har, expected):
    got = ph.hoe_update(np.array([[hoe]]), np.array([[battery_next]]), np.array([[e_har]]),
                        10.0, 0.1)
    assert got[0, 0] == expected


def test_charge_reward_with_and_without_hoe():
    n_u = np.array([[0.5, 0.5]])
    gain = np.array([[2.0, 1.0, 0.0]])
    hoe = np.array([[3.0, 1.0, 4.0]])
    unsat = np.array([[True, True, False]])
    with_hoe = ph.charge_reward(n_u, gain, hoe, unsat, True)
    np.testing.assert_allclose(with_hoe, 0.5 * (2 * 3 + 1 * 1) / (1 + 2 * (3 + 1)))
    without = ph.charge_reward(n_u, gain, hoe, unsat, False)
    np.testing.assert_allclose(without, 0.5 * (2 + 1) / (1 + 2))


def test_penalty_team_and_self():
    pen = np.array([[1.0, 0.0, 2.0]])
    np.testing.assert_array_equal(ph.team_or_self_penalty(pen, 'team'), [[3.0, 3.0, 3.0]])
    np.testing.assert_array_equal(ph.team_or_self_penalty(pen, 'self'), pen)
