"""Hand-computed slots of the model step: reward terms, HoE, H_total, switches."""
import numpy as np
import pytest

from uav_wet.params import Params
from uav_wet.sim import InitialCondition
from uav_wet.sim import physics as ph
from uav_wet.sim.replay import replay

P2 = Params().replace(scenario={'n_uavs': 2, 'n_devices': 2})
HOVER_WET = (168.49 + 1.0) * 7.0  # W*s per slot


def one_slot(params, uav_xy, device_xy, battery, action):
    out = replay(params, InitialCondition(np.array(uav_xy, float), np.array(device_xy, float),
                                          np.array(battery, float)),
                 np.array([action], float).repeat(params.scenario.n_slots, axis=0))
    return out


def test_single_slot_by_hand():
    # one slot, E^exp as for T = 100 (with T = 1 the default B^thr / T would be 10)
    p = P2.replace(scenario={'n_slots': 1}, energy={'expected_energy': 0.1})
    out = one_slot(p, [[50, 50], [150, 150]], [[50, 50], [100, 20]], [4.0, 3.0],
                   [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    e = 3.0130  # one UAV overhead, 7 s (docs/model.md: 3.01 mW*s)
    assert out['harvested'][0] == pytest.approx([e, 0.0], abs=1e-3)
    assert out['device_battery'][1] == pytest.approx([4.0 + e, 3.0], abs=1e-3)
    assert out['hoe'][1].tolist() == [1.0, 2.0]  # fed >= E^exp: max(1-1, 1); starved: 1+1
    b0 = 140000 - HOVER_WET
    b1 = 140000 - 168.49 * 7.0
    assert out['uav_battery'][1] == pytest.approx([b0, b1], abs=0.01)
    # N = [1, 0]; I_l = {0, 1}; numerator = 1 * e * H_0[0]; denominator 1 + 2 * (1 + 1)
    harvested = out['harvested'][0, 0]
    r0 = 0.25 * (harvested / 5.0 + 1e-5 * (out['uav_battery'][1, 0] - 20000))
    r1 = 0.25 * (0.0 + 1e-5 * (out['uav_battery'][1, 1] - 20000))
    assert out['reward'][0] == pytest.approx([r0, r1], rel=1e-12)
    assert out['wet'][0].tolist() == [1, 0] and out['penalty'][0].tolist() == [0, 0]


def test_joint_wet_sums_received_power_and_splits_weight():
    p = P2.replace(scenario={'n_slots': 1})
    # both UAVs 6 m from a device (each alone below P_sen at 7.5 m? use 7 m: alone < P_sen)
    out = one_slot(p, [[93, 50], [107, 50]], [[100, 50], [10, 10]], [4.0, 3.0],
                   [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    g = ph.channel_gain(np.array([[[93.0, 50.0]]]), np.array([[[100.0, 50.0]]]), 5.0,
                        p.channel)[0, 0, 0]
    assert g < ph.dbm_to_w(-10.0) <= 2 * g  # alone nothing, together above sensitivity
    curve = ph.HarvesterCurve(p.harvester)
    assert out['harvested'][0, 0] == pytest.approx(curve(np.array([2 * g]))[0] * 7000)
    # individual harvests are 0, so w = 0 and N_u = 0: only the battery term remains
    expect = 0.25 * 1e-5 * (out['uav_battery'][1] - 20000)
    np.testing.assert_allclose(out['reward'][0], expect, rtol=1e-12)


def test_collision_and_boundary_penalties_team_and_self():
    p = P2.replace(scenario={'n_slots': 1})
    act = [[20.0, np.pi, -1.0], [0.0, 0.0, -1.0]]  # UAV 0 flies out of the area (x < 0)
    out = one_slot(p, [[10, 10], [12, 10]], [[100, 100], [150, 150]], [4.0, 3.0], act)
    # UAV 0 clipped to x = 0 (10 m from UAV 1, no collision after move): PEN^1_0 = 1
    assert out['uav_xy'][1, 0] == pytest.approx([0.0, 10.0])
    assert out['penalty'][0].tolist() == [1.0, 1.0]  # team: every UAV gets the sum
    selfp = p.replace(rules={'penalty': 'self'})
    out = one_slot(selfp, [[10, 10], [12, 10]], [[100, 100], [150, 150]], [4.0, 3.0], act)
    assert out['penalty'][0].tolist() == [1.0, 0.0]
    # before_move collision check sees the 2 m separation at q[t]
    bm = p.replace(rules={'collision_check': 'before_move'})
    out = one_slot(bm, [[10, 10], [12, 10]], [[100, 100], [150, 150]], [4.0, 3.0], act)
    assert out['penalty'][0].tolist() == [3.0, 3.0]
    stay = p.replace(rules={'boundary': 'stay'})
    out = one_slot(stay, [[10, 10], [12, 10]], [[100, 100], [150, 150]], [4.0, 3.0], act)
    assert out['uav_xy'][1, 0].tolist() == [10.0, 10.0]
    assert out['uav_battery'][1, 0] == pytest.approx(140000 - 168.49 * 7)


def test_h_total_counts_only_devices_unsatisfied_at_the_end_and_hoe_area_all():
    p = P2.replace(scenario={'n_slots': 5})
    # UAV 0 hovers over device 0 with WET on (3.01 per slot: 4 -> 10 after 2 slots);
    # device 1 is never served.
    out = one_slot(p, [[50, 50], [150, 150]], [[50, 50], [100, 20]], [4.0, 3.0],
                   [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    assert out['satisfied'].tolist() == [True, False]
    assert out['hoe'][:, 0].tolist() == [1, 1, 0, 0, 0, 0]
    assert out['hoe'][:, 1].tolist() == [1, 2, 3, 4, 5, 6]
    assert out['h_total'] == 2 + 3 + 4 + 5 + 6
    # end_of_slot: device 0 leaves I_l in the slot it crosses B^thr (slot 1), start_of_slot
    # keeps it there for that slot.
    r_end = out['reward'][1, 0]
    out_s = one_slot(p.replace(rules={'unsatisfied_set': 'start_of_slot'}),
                     [[50, 50], [150, 150]], [[50, 50], [100, 20]], [4.0, 3.0],
                     [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    assert out_s['reward'][1, 0] > r_end


def test_use_hoe_false_changes_only_the_charge_term():
    p = P2.replace(scenario={'n_slots': 3})
    args = ([[50, 50], [150, 150]], [[50, 50], [100, 20]], [4.0, 3.0],
            [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    a = one_slot(p, *args)
    b = one_slot(p.replace(reward={'use_hoe': False}), *args)
    np.testing.assert_array_equal(a['device_battery'], b['device_battery'])
    # slot 0: H = [1, 1] -> denominator 1 + 2*2 = 5 with HoE, 1 + 2 = 3 without
    gain = a['device_battery'][1, 0] - a['device_battery'][0, 0]
    batt = 0.25 * 1e-5 * (a['uav_battery'][1, 0] - 20000)
    assert a['reward'][0, 0] == pytest.approx(0.25 * gain / 5 + batt)
    assert b['reward'][0, 0] == pytest.approx(0.25 * gain / 3 + batt)


def test_hover_with_wet_for_the_whole_episode():
    out = one_slot(P2, [[50, 50], [150, 150]], [[50, 50], [100, 20]], [4.0, 3.0],
                   [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    assert out['uav_battery'][-1] == pytest.approx([21357.0, 21357.0], abs=0.5)


def test_wet_position_after_move_radiates_from_the_new_point():
    p = P2.replace(scenario={'n_slots': 1}, rules={'wet_position': 'after_move'})
    args = ([[36, 50], [150, 150]], [[50, 50], [100, 20]], [4.0, 3.0],
            [[2.0, 0.0, 1.0], [0.0, 0.0, -1.0]])  # flies 14 m onto the device
    assert one_slot(p, *args)['harvested'][0, 0] == pytest.approx(3.013, abs=1e-3)
    assert one_slot(P2.replace(scenario={'n_slots': 1}), *args)['harvested'][0, 0] == 0.0


def test_check_transition_takes_the_models_slots_and_refuses_forged_ones():
    """What the controller asks of every recorded slot. Each slot of a float64 episode
    (random actions, training scenario) passes; a forged reward, a NaN, a next state from
    another slot or UAV rows that disagree on the devices do not."""
    from pathlib import Path

    from uav_wet.params import load_params
    from uav_wet.sim import VecEnv
    from uav_wet.sim.model import Model

    params = load_params(Path(__file__).resolve().parents[1] / 'params' / 'paper_train.yaml')
    model, u = Model(params), params.scenario.n_uavs
    env = VecEnv(params, 1, seed=5, dtype=np.float64, auto_reset=False)
    obs, rng, slots = env.reset(), np.random.default_rng(1), []
    for t in range(params.scenario.n_slots):
        a = np.stack([rng.uniform(-5, 25, u), rng.uniform(-4, 4, u), rng.uniform(-1, 1, u)], -1)
        nxt, rew = env.step(a[None])[:2]
        slots.append((obs[0].copy(), a, nxt[0].copy(), rew[0].copy(), t))
        obs = nxt
    dev = env.device_xy[0]
    assert all(model.check_transition(o, a, o2, r, dev, t) is None for o, a, o2, r, t in slots)
    o, a, o2, r, t = slots[40]
    assert 'reward' in model.check_transition(o, a, o2, r + np.eye(u)[0] * 1e6, dev, t)
    nan = a.copy()
    nan[1, 0] = np.nan
    assert 'non-finite values in action' == model.check_transition(o, nan, o2, r, dev, t)
    assert 'next state' in model.check_transition(o, a, slots[41][2], r, dev, t)
    rows = o.copy()
    rows[1, model.layout.hoe] += 1.0
    assert 'disagree' in model.check_transition(rows, a, o2, r, dev, t)
