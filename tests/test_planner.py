"""The route-planning baseline: exact follow-through, plans that replay, re-planning, search
quality, and the scenarios it is held to."""
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from uav_wet.act.baselines import make_baseline
from uav_wet.act.evaluate import evaluate, stacked_initial_conditions
from uav_wet.act.options import loiter_motion, option_env_action, OptionSpace
from uav_wet.act.planner import (
    exhaustive_candidates,
    follow,
    heuristic_candidates,
    n_plans,
    PlannerPolicy,
    Timing,
)
from uav_wet.params import load_params
from uav_wet.sim import InitialCondition, Model, VecEnv
from uav_wet.sim.slots import SlotFacts

ROOT = Path(__file__).resolve().parents[1]
PAPER_TEST = load_params(ROOT / 'params' / 'paper_test.yaml')
PAPER_TRAIN = load_params(ROOT / 'params' / 'paper_train.yaml')
HARD = load_params(ROOT / 'params' / 'hard.yaml')


class Recorder:
    """Wraps a policy and keeps every action it returns."""

    def __init__(self, policy):
        self.policy, self.actions = policy, []

    def reset(self, n):
        self.policy.reset(n)

    def act(self, obs, device_xy, t):
        a = self.policy.act(obs, device_xy, t)
        self.actions.append(np.array(a))
        return a


def test_registered_as_a_baseline():
    assert isinstance(make_baseline('planner', PAPER_TEST), PlannerPolicy)


def test_one_uav_one_device_timing_is_the_model_s():
    """Travel ceil(d / (V theta)) slots at V_max, stop over the device, charge ceil(deficit / e1)
    slots, leave in the last one: the timing model and the roll-out agree."""
    p = PAPER_TEST.replace(scenario={'n_uavs': 1, 'n_devices': 1})
    ic = InitialCondition(np.array([[[10.0, 10.0]]]), np.array([[[150.0, 10.0]]]),
                          np.array([[2.5]]))
    env = VecEnv(p, 1, dtype=np.float64, auto_reset=False)
    obs = env.reset(init=ic)
    policy = PlannerPolicy(p)
    policy.reset(1)
    speeds = []
    for _ in range(p.scenario.n_slots):
        a = policy.act(obs, env.state.device_xy, env.state.t)
        speeds.append(a[0, 0, 0])
        obs, _, _, _, info = env.step(a)
    d = 150.0 - 10.0
    travel = int(np.ceil(d / (20.0 * 7.0)))
    charge = int(np.ceil((10.0 - 2.5) / SlotFacts.of(p).charge_per_slot))
    assert info['slots_to_all_satisfied'][0] == travel + charge
    assert speeds[0] == pytest.approx(min(20.0, d / 7.0))
    # Over the device it hovers until the last charging slot, then already flies off (loiters).
    assert speeds[travel:travel + charge - 1] == [0.0] * (charge - 1)
    assert speeds[travel + charge - 1] > 0
    assert policy.plans_made == 1


@pytest.mark.parametrize('params,episodes', [(PAPER_TEST, 20), (PAPER_TRAIN, 10)])
def test_plans_replay_exactly_through_uav_wet_replay(tmp_path, params, episodes):
    """Every planner action is an ordinary action: `uav-wet replay` of the recorded actions
    gives the evaluated episode back, bit for bit."""
    rec = Recorder(make_baseline('planner', params))
    res = evaluate(params, rec, episodes, 7, record=True)
    k = 3
    ic = stacked_initial_conditions(params, episodes, 7)
    np.savez(tmp_path / 'init.npz', uav_xy=ic.uav_xy[k], device_xy=ic.device_xy[k],
             device_battery=ic.device_battery[k])
    np.savez(tmp_path / 'act.npz', action=np.stack([a[k] for a in rec.actions]))
    yaml = ROOT / 'params' / ('paper_test.yaml' if params is PAPER_TEST else 'paper_train.yaml')
    subprocess.run([sys.executable, '-m', 'uav_wet.cli', 'replay', '--params', str(yaml),
                    '--init', str(tmp_path / 'init.npz'), '--actions', str(tmp_path / 'act.npz'),
                    '--out', str(tmp_path / 'out.npz')], check=True, capture_output=True)
    out = np.load(tmp_path / 'out.npz')
    for key in ('uav_xy', 'uav_battery', 'device_battery', 'harvested', 'hoe', 'wet'):
        np.testing.assert_array_equal(out[key], res['record'][key][k], err_msg=key)
    assert bool(out['satisfied'].all()) == all(res['episodes'][k]['satisfied'])


def test_plans_once_per_episode_and_again_when_the_state_departs():
    params = PAPER_TRAIN
    n = 4
    env = VecEnv(params, n, dtype=np.float64, auto_reset=False)
    obs = env.reset(init=stacked_initial_conditions(params, n, 0))
    policy = PlannerPolicy(params)
    policy.reset(n)
    for _ in range(3):
        obs, *_ = env.step(policy.act(obs, env.state.device_xy, env.state.t))
    assert policy.plans_made == n  # one plan per episode while the world follows it
    # Another policy takes over environment 2 for one slot (as a substituted command would).
    a = policy.act(obs, env.state.device_xy, env.state.t)
    a[2, :, 0] = 0.0
    obs, *_ = env.step(a)
    policy.act(obs, env.state.device_xy, env.state.t)
    assert policy.plans_made == n + 1


def test_same_state_same_plan_and_deterministic_evaluation():
    r1 = evaluate(HARD, 'planner', 3, 11)
    r2 = evaluate(HARD, 'planner', 3, 11)
    assert r1 == r2


def test_follow_targets_the_first_device_this_slot_will_not_satisfy():
    params = PAPER_TEST
    model = Model(params)
    ic = InitialCondition(np.array([[[50.0, 50.0], [150.0, 150.0]]]),
                          np.array([[[50.0, 50.0], [120.0, 50.0], [150.0, 100.0]]]),
                          np.array([[9.5, 3.0, 3.0]]))
    state = model.initial_state(ic)
    space = OptionSpace.from_params(params)
    routes = np.array([[[0, 1, -1], [2, -1, -1]]])
    option, action = follow(state, routes, SlotFacts.of(params), space)
    # UAV 0 is over device 0, which this slot completes (9.5 + 3.01 >= 10): it radiates and
    # already flies to device 1; UAV 1 flies to device 2 with WET off (nothing in reach).
    np.testing.assert_array_equal(option, [[2 * 1 + 1, 2 * 2 + 0]])
    np.testing.assert_allclose(action[0, 0], [min(20.0, 70.0 / 7.0), 0.0, 1.0])
    np.testing.assert_allclose(action[0, 1], [50.0 / 7.0, -np.pi / 2, -1.0])
    np.testing.assert_array_equal(option_env_action(option, state.uav_xy, state.device_xy,
                                                    space), action)


def test_loiter_orbits_are_the_cheapest_flight_apart_and_inside():
    """Each UAV loiters at V* on its own orbit: inside the area, d_min apart once there."""
    for params in (PAPER_TEST, PAPER_TRAIN, HARD):
        space = OptionSpace.from_params(params)
        u = params.scenario.n_uavs
        rng = np.random.default_rng(0)
        xy = rng.uniform(0, 1, (200, u, 2)) * np.asarray(space.area)
        for _ in range(40):
            speed, heading = loiter_motion(xy, space)
            xy = xy + (speed * space.slot_length)[..., None] * np.stack(
                [np.cos(heading), np.sin(heading)], -1)
            assert (xy >= 0).all() and (xy <= np.asarray(space.area)).all()
        r = np.hypot(*(xy - 0.5 * np.asarray(space.area)).transpose(2, 0, 1))
        np.testing.assert_allclose(r, np.broadcast_to(space.orbits(u), r.shape), rtol=1e-9)
        np.testing.assert_allclose(speed, space.loiter_speed)
        gap = np.hypot(*(xy[:, :, None] - xy[:, None]).transpose(3, 0, 1, 2))
        gap[:, np.arange(u), np.arange(u)] = np.inf
        assert gap.min() >= params.reward.min_separation


def test_heuristic_search_finds_the_exhaustive_optimum_on_small_instances():
    params = PAPER_TRAIN.replace(scenario={'n_devices': 5, 'n_uavs': 3})
    facts = SlotFacts.of(params)
    model = Model(params)
    worse = 0
    for seed in range(15):
        ic = stacked_initial_conditions(params, 1, 500 + seed)
        state = model.initial_state(ic)
        tm = Timing(state, 0, params, facts)
        best = tm.cost(exhaustive_candidates(tm, 3, 1)[0])
        found = tm.cost(heuristic_candidates(tm, 3, 4, restarts=4)[0])
        assert found >= best - 1e-9
        worse += found > best + 1e-9
    assert worse <= 2
    assert n_plans(6, 4) == 60480


def test_planner_beats_greedy_on_the_hard_scenario():
    planner = evaluate(HARD, 'planner', 12, 2_000_000)['summary']
    greedy = evaluate(HARD, 'greedy', 12, 2_000_000)['summary']
    assert planner['all_satisfied_rate'] >= 0.9
    assert planner['h_total_mean'] < greedy['h_total_mean']
    assert planner['battery_constraint_rate'] == 1.0


def test_planner_keeps_the_uavs_apart():
    """Separation (P1d): a handful of PEN^0 flags per hundred episodes at most."""
    r = evaluate(PAPER_TRAIN, 'planner', 20, 4_000_000)
    assert sum(e['collisions'] for e in r['episodes']) <= 4


@pytest.mark.parametrize('params', [PAPER_TEST, PAPER_TRAIN])
def test_planner_serves_the_paper_scenarios_no_slower_than_greedy(params):
    planner = evaluate(params, 'planner', 20, 3_000_000)['summary']
    greedy = evaluate(params, 'greedy', 20, 3_000_000)['summary']
    assert planner['all_satisfied_rate'] == 1.0
    assert planner['slots_to_all_satisfied_median'] <= greedy['slots_to_all_satisfied_median']
    assert planner['hoe_area_mean'] < greedy['hoe_area_mean']


def test_the_planner_serves_fewer_devices_rather_than_break_the_battery_reserve():
    """With just enough energy for T slots at the cheapest speed and a little more (500 W*s
    above the floor of uav-wet bound), serving every device breaks B_u^min; the planner then
    cuts its routes short and every UAV ends above B_u^min. With more energy it serves all."""
    from uav_wet.sim.bounds import bounds

    p = PAPER_TEST
    floor = bounds(p, 1, 0)['summary']['uav_energy_floor_ws']
    tight = p.replace(energy={'uav_battery_max': p.energy.uav_battery_min + floor + 500.0})
    res = evaluate(tight, 'planner', 6, 0)['summary']
    assert res['battery_constraint_rate'] == 1.0 and res['all_satisfied_rate'] < 1.0, res
    roomy = p.replace(energy={'uav_battery_max': p.energy.uav_battery_min + floor + 3000.0})
    res = evaluate(roomy, 'planner', 6, 0)['summary']
    assert res['battery_constraint_rate'] == 1.0 and res['all_satisfied_rate'] == 1.0, res
