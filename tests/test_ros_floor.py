"""``uav-wet bench floor``: the bare-rclpy floor of a lockstep slot (uav_wet_ros.bench.floor),
run briefly with real processes on loopback; the figures must be measured ones and the bounds
follow from them."""
from __future__ import annotations

import argparse
import os

import pytest

from uav_wet.paths import REPO
from uav_wet_ros.bench import floor as floor_bench

TEST = REPO / 'params' / 'paper_test.yaml'

pytestmark = pytest.mark.ros


@pytest.mark.slow
def test_floor_measures_each_variant_and_derives_its_bounds(monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', str((os.getpid() + 71) % 100 + 1))
    real = floor_bench.stand_ins(str(TEST), 0, n=200)
    assert 0 < real['model_step_ms'] < 50 and 0 < real['decision_ms'] < 50
    # The measured stand-ins (~0.2 ms) are within the run-to-run noise of the messages' own CPU
    # on a loaded machine; busy loops of a few ms show whether the CPU they spend is counted.
    work = {'model_step_ms': 4.0, 'decision_ms': 2.0}
    monkeypatch.setattr(floor_bench, 'stand_ins', lambda *_a, **_k: dict(work))
    out = floor_bench.bench_floor(argparse.Namespace(params=None, seconds=0.5, seed=0))
    assert out['stand_ins'] == work
    v = out['variants']
    procs = ['world', 'uav0', 'uav1', 'uav2', 'uav3', 'controller']
    for name, want in (('messages', procs), ('messages_and_compute', procs),
                       ('recording_tap', procs + ['tap'])):
        got = v[name]
        assert got['slots'] > 0 and got['slots_per_s'] > 0, name
        assert list(got['cpu_ms_per_slot_by_process']) == want, name
        assert got['cpu_ms_per_slot'] == pytest.approx(
            sum(got['cpu_ms_per_slot_by_process'].values()), abs=1e-2)
        assert got['cpu_ms_per_slot_by_process']['world'] > 0, name
    # The busy loops are CPU the world and the agents really spent.
    mc, bare = v['messages_and_compute'], v['messages']
    for proc, ms in (('world', work['model_step_ms']), ('uav0', work['decision_ms'])):
        assert mc['cpu_ms_per_slot_by_process'][proc] > (
            bare['cpu_ms_per_slot_by_process'][proc] + 0.8 * ms), proc
    b = out['bounds']
    assert b['cpu_ms_per_slot_at_least'] == mc['cpu_ms_per_slot']
    assert 0 < b['two_sims_speedup_at_most'] <= 2.0
    assert b['recording_tap_cost'] == pytest.approx(
        1 - v['recording_tap']['slots_per_s'] / mc['slots_per_s'], abs=2e-3)


def test_the_module_alone_says_how_to_run_it(capsys):
    assert floor_bench.main([]) == 2
    assert 'uav-wet bench floor' in capsys.readouterr().err
