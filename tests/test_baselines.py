"""The no-learning baselines: interface, seeding, and the greedy heuristic's promises."""
from pathlib import Path

import numpy as np
import pytest

from uav_wet.act.baselines import BASELINES, make_baseline
from uav_wet.errors import UserError
from uav_wet.params import load_params, Params
from uav_wet.sim import InitialCondition, VecEnv
from uav_wet.sim import physics as ph
from uav_wet.sim.physics import charging_radius, min_power_speed

ROOT = Path(__file__).resolve().parents[1]
PAPER_TEST = load_params(ROOT / 'params' / 'paper_test.yaml')
PRESET_B = load_params(ROOT / 'params' / 'preset_b_test.yaml')


def rollout(params: Params, name: str, init: InitialCondition | None = None, n: int = 1,
            seed: int = 0, dtype: type = np.float64):
    """One batched episode; returns (final info, per-slot list of (state before, action),
    the environment)."""
    env = VecEnv(params, n_envs=n, seed=seed, dtype=dtype, auto_reset=False)
    obs = env.reset(init=init)
    policy = make_baseline(name, params, seed)
    policy.reset(n)
    trace = []
    info = {}
    for _ in range(params.scenario.n_slots):
        state = env.state
        action = policy.act(obs, state.device_xy, state.t)
        trace.append((state, action))
        obs, _, _, _, info = env.step(action)
    return info, trace, env


def one_env(uav_xy, device_xy, device_battery) -> InitialCondition:
    return InitialCondition(np.asarray(uav_xy, float)[None], np.asarray(device_xy, float)[None],
                            np.asarray(device_battery, float)[None])


def test_helpers_match_model_check_numbers():
    v, p = min_power_speed(PAPER_TEST)
    assert v == pytest.approx(10.21, abs=0.01)
    assert p == pytest.approx(126.0, abs=0.05)
    assert charging_radius(PAPER_TEST) == pytest.approx(6.62, abs=0.01)
    assert charging_radius(PAPER_TEST, 2) == pytest.approx(8.06, abs=0.01)
    # Preset B's minimum lies beyond V_max, so the cheapest speed is V_max itself.
    assert min_power_speed(PRESET_B)[0] == PRESET_B.scenario.max_speed
    assert charging_radius(PAPER_TEST.replace(channel={'tx_power': 1e-6})) == 0.0


def test_unknown_baseline_is_a_user_error():
    with pytest.raises(UserError, match='unknown baseline'):
        make_baseline('smart', PAPER_TEST, 0)
    assert BASELINES == ('random', 'hover', 'greedy', 'planner', 'random_options')


@pytest.mark.parametrize('name', BASELINES)
def test_action_shape_and_finiteness(name):
    _, trace, _ = rollout(PAPER_TEST, name, n=3)
    for _, a in trace:
        assert a.shape == (3, 2, 3)
        assert np.isfinite(a).all()


def test_random_is_uniform_in_the_box_and_seeded():
    env = VecEnv(PAPER_TEST, n_envs=500, seed=0, dtype=np.float64)
    obs = env.reset()
    a1 = make_baseline('random', PAPER_TEST, 7)
    a1.reset(500)
    x = a1.act(obs, env.state.device_xy, env.state.t)
    assert (x[..., 0] >= 0).all() and (x[..., 0] <= PAPER_TEST.scenario.max_speed).all()
    assert (np.abs(x[..., 1]) <= np.pi).all() and (np.abs(x[..., 2]) <= 1).all()
    assert 0.4 < (x[..., 2] >= 0).mean() < 0.6  # WET on about half the time
    a1.reset(500)
    # reset restarts the stream
    assert np.array_equal(a1.act(obs, env.state.device_xy, env.state.t), x)
    other = make_baseline('random', PAPER_TEST, 8)
    other.reset(500)
    assert not np.array_equal(other.act(obs, env.state.device_xy, env.state.t), x)


def test_hover_stays_put_with_wet_on():
    info, trace, env = rollout(PAPER_TEST, 'hover', n=2)
    start = trace[0][0].uav_xy
    assert np.array_equal(env.state.uav_xy, start)
    assert (info['wet'] == 1).all()


def test_greedy_serves_paper_test_within_budget():
    info, _, _ = rollout(PAPER_TEST, 'greedy', n=50)
    assert info['satisfied'].all()
    assert (info['uav_battery'] >= PAPER_TEST.energy.uav_battery_min).all()
    assert (info['collisions'] == 0).all() and (info['out_of_area'] == 0).all()
    assert (info['slots_to_all_satisfied'] <= 20).all()


def test_greedy_never_ends_below_b_min_under_preset_b_and_hover_does():
    info, _, _ = rollout(PRESET_B, 'greedy', n=50)
    assert info['satisfied'].all()
    assert (info['uav_battery'] >= PRESET_B.energy.uav_battery_min).all()
    # The check can fail: hovering (1371 W) for 100 s drains this UAV below B_u^min.
    info, _, _ = rollout(PRESET_B, 'hover', n=5)
    assert (info['uav_battery'] < PRESET_B.energy.uav_battery_min).all()


def test_greedy_respects_a_binding_energy_reserve():
    # Just enough battery to loiter 100 slots at the cheapest speed, plus ~2 hover slots
    # (hovering costs 434 W*s per slot more than loitering), too little for 3 devices.
    _, p_min = min_power_speed(PRESET_B)
    e_min = p_min * PRESET_B.scenario.slot_length * PRESET_B.scenario.n_slots
    tight = PRESET_B.replace(energy={'uav_battery_max': 20000.0 + e_min + 900.0})
    info, trace, _ = rollout(tight, 'greedy', n=20)
    assert (info['uav_battery'] >= tight.energy.uav_battery_min - 1e-6).all()
    assert not info['satisfied'].all()  # the reserve really constrained it
    # ... and the reserve holds after every single slot, not only at the end.
    t_all = tight.scenario.n_slots
    for t, (state, _) in enumerate(trace[1:], start=1):
        reserve = tight.energy.uav_battery_min + (t_all - t) * p_min * \
            tight.scenario.slot_length
        assert (state.uav_battery >= reserve - 1e-6).all()


def test_greedy_flies_without_overshoot_then_hovers_and_charges():
    init = one_env([[100.0, 100.0], [10.0, 10.0]], [[130.0, 100.0], [10.0, 190.0],
                                                   [190.0, 190.0]], [3.0, 3.0, 3.0])
    env = VecEnv(PAPER_TEST, 1, dtype=np.float64, auto_reset=False)
    obs = env.reset(init=init)
    pol = make_baseline('greedy', PAPER_TEST, 0)
    pol.reset(1)
    a = pol.act(obs, env.state.device_xy, env.state.t)
    assert a[0, 0, 0] == pytest.approx(30.0 / 7.0)  # 30 m in one 7 s slot, no overshoot
    assert a[0, 0, 2] < 0  # nothing within reach yet: WET off
    obs, *_ = env.step(a)
    np.testing.assert_allclose(env.state.uav_xy[0, 0], [130.0, 100.0], atol=1e-9)
    a = pol.act(obs, env.state.device_xy, env.state.t)
    assert a[0, 0, 0] == 0.0 and a[0, 0, 2] >= 0  # hover over it, WET on
    battery = env.state.device_battery[0, 0]
    env.step(a)
    assert env.state.device_battery[0, 0] == pytest.approx(battery + 3.01, abs=0.01)


def test_greedy_loiters_at_min_power_speed_inside_the_area():
    info, trace, _ = rollout(PAPER_TEST, 'greedy', n=20)
    v_star, _ = min_power_speed(PAPER_TEST)
    late = np.stack([a for _, a in trace[40:]])  # every device is long satisfied
    assert (late[..., 2] < 0).all()  # WET off
    assert np.median(late[..., 0]) == pytest.approx(v_star)
    assert (late[..., 0] > 0.5 * v_star).mean() > 0.95  # moving, not hovering
    assert (info['out_of_area'] == 0).all()


@pytest.mark.parametrize('n_uavs,n_devices', [(4, 2), (3, 1)])
def test_more_uavs_than_devices(n_uavs, n_devices):
    p = PAPER_TEST.replace(scenario={'n_uavs': n_uavs, 'n_devices': n_devices})
    info, _, _ = rollout(p, 'greedy', n=20)
    assert info['satisfied'].all()
    assert (info['collisions'] == 0).all()
    # In the first slot each device is claimed by exactly one UAV, the others loiter.
    env = VecEnv(p, n_envs=20, seed=1, dtype=np.float64)
    obs = env.reset()
    pol = make_baseline('greedy', p, 0)
    pol.reset(20)
    pol.act(obs, env.state.device_xy, env.state.t)
    for row in pol.target:
        claimed = row[row >= 0]
        assert sorted(claimed) == list(range(n_devices))


def test_greedy_with_zero_initial_hoe_goes_to_the_nearest_device():
    p = PAPER_TEST.replace(energy={'initial_hoe': 0.0})
    init = one_env([[100.0, 100.0], [0.0, 0.0]], [[60.0, 100.0], [150.0, 100.0],
                                                 [100.0, 190.0]], [3.0, 3.0, 3.0])
    env = VecEnv(p, 1, dtype=np.float64, auto_reset=False)
    obs = env.reset(init=init)
    pol = make_baseline('greedy', p, 0)
    pol.reset(1)
    a = pol.act(obs, env.state.device_xy, env.state.t)
    assert a[0, 0, 1] == pytest.approx(np.pi)  # device 0 at 40 m, due west
    info, _, _ = rollout(p, 'greedy', n=20)
    assert info['satisfied'].all()


def test_greedy_keeps_uavs_apart_over_close_devices():
    # Two devices 3 m apart (< d_min = 5 m): both UAVs cannot hover straight over theirs.
    init = one_env([[50.0, 50.0], [150.0, 50.0]], [[100.0, 100.0], [103.0, 100.0],
                                                   [100.0, 160.0]], [3.0, 3.0, 3.0])
    info, trace, env = rollout(PAPER_TEST, 'greedy', init=init)
    assert info['satisfied'].all()
    assert info['collisions'][0] == 0
    for state, _ in trace:
        d = np.hypot(*(state.uav_xy[0, 0] - state.uav_xy[0, 1]))
        assert d >= PAPER_TEST.reward.min_separation or state.t[0] == 0


def test_greedy_survives_auto_reset_in_float32():
    p = load_params(ROOT / 'params' / 'paper_train.yaml')
    env = VecEnv(p, n_envs=16, seed=3, dtype=np.float32, auto_reset=True)
    obs = env.reset()
    pol = make_baseline('greedy', p, 0)
    pol.reset(16)
    done_count = 0
    for _ in range(2 * p.scenario.n_slots):
        obs, _, _, trunc, info = env.step(pol.act(obs, env.state.device_xy, env.state.t))
        if trunc.any():
            done_count += 1
            assert info['satisfied'][trunc].all()
            assert (info['out_of_area'][trunc] == 0).all()
            assert (info['uav_battery'][trunc] >= p.energy.uav_battery_min).all()
    assert done_count == 2


def test_greedy_wet_matches_the_sensitivity():
    # WET on exactly when this UAV alone reaches P_sen at some unsatisfied device.
    _, trace, _ = rollout(PAPER_TEST, 'greedy', n=10)
    p_sen = ph.dbm_to_w(PAPER_TEST.harvester.sensitivity_dbm)
    for state, a in trace[:15]:
        g = ph.channel_gain(state.uav_xy, state.device_xy, PAPER_TEST.scenario.altitude,
                            PAPER_TEST.channel)
        unsat = state.device_battery < PAPER_TEST.energy.device_threshold
        want = ((g >= p_sen) & unsat[:, None, :]).any(axis=2)
        assert np.array_equal(a[..., 2] >= 0, want)


@pytest.mark.parametrize('rule,value', [('wet_position', 'after_move'), ('boundary', 'stay'),
                                        ('collision_check', 'before_move')])
def test_greedy_under_the_other_rule_switches(rule, value):
    p = PAPER_TEST.replace(rules={rule: value})
    info, _, _ = rollout(p, 'greedy', n=20)
    assert info['satisfied'].all()
    assert (info['collisions'] == 0).all() and (info['out_of_area'] == 0).all()
    assert (info['uav_battery'] >= p.energy.uav_battery_min).all()
