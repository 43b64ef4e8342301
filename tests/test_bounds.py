"""``uav-wet bound`` and the limits beside ``uav-wet evaluate`` (uav_wet.sim.bounds): lower bounds
that no policy beats, checked against the planner and greedy on seeded episodes, and scenarios
where they say a target is impossible."""
import json
import subprocess
import sys

import numpy as np
import pytest
from support import REPO

from uav_wet.act.evaluate import evaluate
from uav_wet.params import load_params
from uav_wet.sim import physics as ph
from uav_wet.sim.bounds import bounds, cheapest_speed, harvest_per_slot, reach

PAPER_TEST = load_params(REPO / 'params' / 'paper_test.yaml')
HARD = load_params(REPO / 'params' / 'hard.yaml')


def cli(*args):
    return subprocess.run([sys.executable, '-m', 'uav_wet.cli', *args], capture_output=True,
                          text=True, timeout=300, cwd=REPO)


@pytest.mark.parametrize('params, episodes', [(PAPER_TEST, 20), (HARD, 8)],
                         ids=['paper_test', 'hard'])
def test_no_policy_beats_the_bounds(params, episodes):
    seed = 500
    limits = bounds(params, episodes, seed)
    T = params.scenario.n_slots
    for policy in ('planner', 'greedy'):
        res = evaluate(params, policy, episodes, seed)
        for ep, lim in zip(res['episodes'], limits['episodes']):
            assert ep['seed'] == lim['seed']
            got = ep['slots_to_all_satisfied']
            need = lim['slots_to_all_satisfied_at_least']
            assert (got if got is not None else T + 1) >= need, (policy, ep['seed'])
            used = params.energy.uav_battery_max - np.asarray(ep['uav_battery_final'])
            assert (used >= lim['uav_energy_floor_ws'] - 1e-6).all(), (policy, ep['seed'])
    s = limits['summary']
    assert s['battery_constraint_possible'] and s['all_satisfiable_rate'] == 1.0
    assert 0 < s['slots_to_all_satisfied_at_least_median'] <= T


def test_the_constants_of_the_bounds():
    v, p = cheapest_speed(HARD)
    grid = np.linspace(0, HARD.scenario.max_speed, 100001)
    assert p <= ph.propulsion_power(grid, HARD.propulsion).min() + 1e-9
    assert 0 <= v <= HARD.scenario.max_speed
    r = reach(PAPER_TEST)  # all UAVs at r deliver P_sen together, a bit farther less
    p_sen = ph.dbm_to_w(PAPER_TEST.harvester.sensitivity_dbm)
    u, tx = PAPER_TEST.scenario.n_uavs, PAPER_TEST.channel.tx_power
    gain = ph.channel_gain(np.zeros((1, 1, 2)), np.array([[[r, 0.0], [r + 0.01, 0.0]]]),
                           PAPER_TEST.scenario.altitude, PAPER_TEST.channel)[0, 0]
    assert u * tx * gain[0] >= p_sen > u * tx * gain[1]
    assert harvest_per_slot(PAPER_TEST, u) >= harvest_per_slot(PAPER_TEST, 1) > 0


def test_the_bounds_say_when_a_target_is_impossible():
    # batteries too small for T slots at the cheapest speed: no policy keeps B_min
    small = PAPER_TEST.replace(energy={'uav_battery_max': 60000.0})
    s = bounds(small, 5, 0)['summary']
    assert not s['battery_constraint_possible'] and s['uav_energy_floor_ws'] > 40000.0
    res = evaluate(small, 'planner', 5, 0)
    assert res['summary']['battery_constraint_rate'] == 0.0
    # a threshold no device can reach in T slots even with every UAV above it
    e = harvest_per_slot(PAPER_TEST, PAPER_TEST.scenario.n_uavs)
    far = PAPER_TEST.replace(energy={'device_threshold': e * 150, 'device_battery_max': e * 200})
    b = bounds(far, 3, 0)
    assert b['summary']['all_satisfiable_rate'] == 0.0
    assert all(x['slots_to_all_satisfied_at_least'] > far.scenario.n_slots
               for x in b['episodes'])


def test_bound_command_and_the_limits_beside_evaluate(tmp_path):
    out = tmp_path / 'b.json'
    r = cli('bound', '--params', 'params/hard.yaml', '--episodes', '4', '--seed', '7',
            '--json', str(out))
    assert r.returncode == 0, r.stderr
    assert 'slots to all satisfied >=' in r.stdout and 'UAV energy floor' in r.stdout
    got = json.loads(out.read_text())
    assert [e['seed'] for e in got['episodes']] == [7, 8, 9, 10]
    assert got['summary'] == bounds(HARD, 4, 7)['summary']
    ev = tmp_path / 'e.json'
    r = cli('evaluate', '--params', 'params/hard.yaml', '--policy', 'greedy', '--episodes', '4',
            '--seed', '7', '--json', str(ev))
    assert r.returncode == 0, r.stderr
    assert 'limits (uav-wet bound)' in r.stdout
    assert json.loads(ev.read_text())['bounds'] == got['summary']
    r = cli('bound', '--params', 'params/hard.yaml', '--episodes', '0')
    assert r.returncode != 0 and '--episodes' in r.stderr and 'Traceback' not in r.stderr
