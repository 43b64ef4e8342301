"""Demand that changes (``dynamics``): off, the paper's model bit for bit; on, each device drains
at its own hidden rate with bursts, from a seed per episode; the parts that run the static model
only refuse it with one line."""
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from uav_wet.act.evaluate import evaluate
from uav_wet.errors import UserError
from uav_wet.params import load_params, ParamError, Params
from uav_wet.sim import VecEnv
from uav_wet.sim.dynamics import Demand
from uav_wet.sim.replay import replay

ROOT = Path(__file__).resolve().parents[1]
ON_DEMAND = load_params(ROOT / 'params' / 'on_demand.yaml')


def test_off_is_the_paper_model_and_keeps_every_digest():
    p = Params()
    assert not p.dynamics.enabled and p.digest() == '3e27e0b0b2d47354'  # as before the group
    assert 'dynamics' in p.to_dict()
    on = p.replace(dynamics={'enabled': True})
    assert on.digest() != p.digest()
    # Enabled with zero consumption and no bursts: the static model's episode, bit for bit.
    a = evaluate(p, 'greedy', 3, 4, record=True)['record']
    b = evaluate(on, 'greedy', 3, 4, record=True)['record']
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_devices_drain_at_hidden_rates_with_bursts_seeded_per_episode():
    p = ON_DEMAND.replace(energy={'device_initial_range': [18.0, 20.0]})  # long-lived
    d = p.dynamics
    r = evaluate(p, 'hover', 4, 10, record=True)['record']  # nobody charges anything
    bat = r['device_battery']  # (N, T+1, I)
    drop = bat[:, :-1] - bat[:, 1:]
    live = bat[:, 1:] > 0
    lo, hi = d.consumption_range
    assert (drop[live] >= lo - 1e-12).all()
    # The slots without a burst drop by the device's own rate, constant over the episode.
    rate = np.nanmedian(np.where(live, drop, np.nan), axis=1)
    assert ((rate >= lo) & (rate <= hi)).all() and np.unique(rate.round(9)).size > 4
    bursts = live & (drop > rate[:, None, :] + 1e-9)
    share = bursts.sum() / live.sum()
    assert 0.0 < share < 5 * d.burst_probability
    assert (drop[bursts] - np.broadcast_to(rate[:, None, :], drop.shape)[bursts]
            >= d.burst_energy[0] - 1e-9).all()
    # Same seed, same demand; an episode's demand does not depend on the others beside it.
    again = evaluate(p, 'hover', 1, 12, record=True)['record']['device_battery'][0]
    np.testing.assert_array_equal(again, bat[2])
    assert not np.array_equal(bat[0], bat[1])


def test_the_reward_counts_the_energy_delivered_and_satisfied_devices_fall_back():
    p = ON_DEMAND
    r = evaluate(p, 'planner', 2, 0, record=True)
    rec = r['record']
    thr = p.energy.device_threshold
    sat = rec['device_battery'] >= thr
    fell = sat[:, :-1] & ~sat[:, 1:]
    assert fell.any()  # a satisfied device falls below B^thr again
    assert (rec['hoe'][:, 1:][fell] > 0).all()
    # The charging reward is never negative for the UAVs that delivered energy (the drain is
    # the devices' own, not a UAV's doing); xi2 makes the rest of r_u.
    env = VecEnv(p, 1, dtype=np.float64, auto_reset=False)
    env.reset(seed=3)
    total = 0.0
    for _ in range(20):
        _, reward, *_ = env.step(np.tile([[0.0, 0.0, 1.0]], (1, 2, 1)))
        total += float(reward.sum())
    assert total >= 0.0


def test_training_environments_draw_a_fresh_demand_for_every_episode():
    p = ON_DEMAND.replace(scenario={'n_slots': 5})
    env = VecEnv(p, 3, seed=7, dtype=np.float64)
    env.reset()
    first = env.demand.rates.copy()
    for _ in range(5):
        env.step(np.zeros((3, 2, 3)))
    assert not np.array_equal(first, env.demand.rates)  # auto-reset: new episodes, new rates
    again = VecEnv(p, 3, seed=7, dtype=np.float64)
    again.reset()
    np.testing.assert_array_equal(again.demand.rates, first)
    demand = Demand(p, 2)
    demand.reset([5, 5])
    np.testing.assert_array_equal(demand.rates[0], demand.rates[1])


@pytest.mark.parametrize('change, words', [
    ({'consumption_range': [0.5, 0.1]}, 'dynamics.consumption_range'),
    ({'burst_energy': [0.0, 50.0]}, 'dynamics.burst_energy'),
    ({'burst_probability': 1.5}, 'dynamics.burst_probability'),
    ({'burst_probability': float('nan')}, 'dynamics.burst_probability'),
])
def test_bad_dynamics_values_are_refused_naming_the_key(change, words):
    with pytest.raises(ParamError, match=words):
        Params().replace(dynamics=change)


def test_the_static_model_only_parts_refuse_dynamics_in_one_line():
    ic = (np.zeros((2, 2)), np.ones((6, 2)), np.full(6, 3.0))
    with pytest.raises(UserError, match='dynamics.enabled is true'):
        replay(ON_DEMAND, ic, np.zeros((300, 2, 3)))
    r = subprocess.run([sys.executable, '-m', 'uav_wet.cli', 'up', '--params',
                        str(ROOT / 'params' / 'on_demand.yaml'), '--policy', 'greedy',
                        '--exit-after-episode'], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and 'dynamics.enabled is true' in r.stderr, r.stderr
    assert 'Traceback' not in r.stderr and len(r.stderr.strip().splitlines()) == 1
