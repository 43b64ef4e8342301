"""`make demo`: the shipped actor's tables (against planner and greedy) and plots, and its ROS 2
episode."""
import os
import subprocess
import sys

import pytest


def run_demo(tmp_path, *extra):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(os.getpid() % 90 + 5))
    return subprocess.run([sys.executable, '-m', 'uav_wet.cli', 'demo', '--out', str(tmp_path),
                           '--episodes', '2', *extra], env=env, capture_output=True, text=True,
                          timeout=300)


def test_demo_without_ros(tmp_path):
    p = run_demo(tmp_path, '--no-ros')
    assert p.returncode == 0, p.stderr
    assert 'all devices satisfied        100.0 %' in p.stdout
    for name in ('trajectories', 'device_battery', 'wet_decisions'):
        assert (tmp_path / f'{name}.png').stat().st_size > 10_000
    assert (tmp_path / 'evaluation.json').exists()


@pytest.mark.ros
def test_demo_ros_episode_matches_in_process(tmp_path):
    p = run_demo(tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert 'same trajectory as in-process `uav-wet evaluate --seed 0`: yes' in p.stdout
    assert (tmp_path / 'ros' / 'episode.npz').exists()
    assert (tmp_path / 'ros' / 'trajectories.png').exists()
    assert (tmp_path / 'ros' / 'experience.uwx').stat().st_size > 0
