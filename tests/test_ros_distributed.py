"""Distributed training over ROS 2 with real nodes on loopback: ``uav-wet up --train``
with two simulators, a controller killed with SIGKILL and restarted, a world restarted, and a
world with the wrong reward refused. Small networks (``--train-param width:=16``) keep it short.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from support import read_json, wait_for

from uav_wet.records.experience import read_experience
from uav_wet_ros.system.supervisor import ros_env, stop_process, System
from uav_wet_ros.system.up import commands, Config

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
TEST = str(REPO / 'params' / 'paper_test.yaml')
SMALL = ['width:=16', 'depth:=2', 'global_hidden:=16', 'att_dim:=8', 'learning_starts:=200',
         'batch_size:=32', 'n_envs:=2', 'eval_every:=2', 'eval_episodes:=2',
         'speed_map:=cartesian', 'train_xi2:=1e-6']


@pytest.mark.slow
def test_up_train_two_sims(domain, tmp_path):
    out, stats = tmp_path / 'run', tmp_path / 'stats'
    cmd = [sys.executable, '-m', 'uav_wet.cli', 'up', '--train', '--sims', '2', '--params-file',
           TEST, '--out', str(out), '--stats-dir', str(stats), '--log-dir', str(tmp_path / 'l'),
           *(a for p in [*SMALL, 'episodes:=8'] for a in ('--train-param', p))]
    res = subprocess.run(cmd, env=ros_env(domain), capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stderr + (tmp_path / 'l' / 'controller.log').read_text()
    rows = (out / 'progress.csv').read_text().splitlines()
    assert len(rows) == 1 + 4  # 8 episodes in rows of n_envs = 2
    _, x = read_experience(out / 'experience.uwx')
    assert len(np.unique(x['run'])) == 2  # experience from both simulators
    assert x['device_xy'].shape[1:] == (3, 2)
    version = json.loads((out / 'version.json').read_text())['version']
    ctrl = read_json(stats / 'controller.json')
    assert ctrl['finished'] and ctrl['version'] == version and version >= 2
    assert ctrl['refused'] == {'/sim0': 0, '/sim1': 0}
    assert ctrl['invalid'] == {'/sim0': 0, '/sim1': 0}  # every true slot passes the model check
    assert ctrl['updates'] > 0 and ctrl['transitions'] == ctrl['records']
    for j in range(2):
        for k in range(2):
            agent = read_json(stats / f'sim{j}_uav{k}.json')
            assert agent['mode'] == 'train' and agent['policy_version'] >= 2
            assert not agent['torch_imported']
    for name in ('policy', 'best'):
        assert (out / name / 'actor.safetensors').exists()


@pytest.mark.slow
def test_controller_down_10_s_loses_no_slot(domain, tmp_path):
    """The controller SIGKILLed for 10 s while the world trains on, then restarted: every
    slot the world produced (its complete episodes) is in the experience file exactly once (the
    world keeps the latest itf.OUTAGE_SLOTS global/* slots, latched; the restarted controller
    takes the backlog and drops what it already had)."""
    from uav_wet_ros.wire import topics as itf

    out, stats = tmp_path / 'run', tmp_path / 'stats'
    cfg = Config(params_file=TEST, policy='', experience='', train=True, sims=1, out=str(out),
                 stats_dir=str(stats), train_params=[*SMALL, 'episodes:=100000'],
                 controller_params=['checkpoint_every_s:=2.0'],
                 manager_params=['on_failure.controller:=continue'])  # restarted by hand
    cmds = commands(cfg)
    env = ros_env(domain)
    system = System(cmds, env, tmp_path / 'logs')
    world_stats = stats / 'world0.json'
    try:
        wait_for(lambda: read_json(world_stats).get('episodes_done', 0) >= 3
                 and (out / 'checkpoint.pt').exists(), 150, 'three episodes and a checkpoint')
        ctrl = system.procs['controller']
        os.killpg(ctrl.pid, signal.SIGKILL)
        killed = time.monotonic()
        ctrl.wait(10)
        before = read_json(world_stats).get('episodes_done', 0)
        time.sleep(10.0)
        produced = (read_json(world_stats).get('episodes_done', 0) - before) * 100
        log = open(tmp_path / 'logs' / 'controller2.log', 'w')
        system.procs['controller'] = subprocess.Popen(
            cmds['controller'], env=env, stdout=log, stderr=subprocess.STDOUT,
            start_new_session=True)
        # Back: its readers of global/* exist (made before it opens the experience file), and
        # DDS delivers them the backlog the world keeps; taking it all may take longer.
        wait_for(lambda: 'recording experience to' in (tmp_path / 'logs' /
                                                      'controller2.log').read_text(), 90,
                 'the restarted controller', poll=0.1)
        down = (read_json(world_stats)['episodes_done'] - before + 1) * 100
        down_s = time.monotonic() - killed
        wait_for(lambda: read_json(stats / 'controller.json').get('resumed'), 90,
                 'the restarted controller')
        # the guarantee holds for what the world keeps: the slots of the whole downtime
        assert down < itf.OUTAGE_SLOTS, \
            f'{down} slots in the {down_s:.1f} s the controller was down'
        target = read_json(world_stats)['episodes_done'] + 3
        wait_for(lambda: read_json(world_stats).get('episodes_done', 0) >= target, 120,
                 'three more episodes')
        # The backlog taken before the world stops (the controller's records reach the world's
        # complete episodes while it goes on): the world's flush on SIGINT (STOP_FLUSH_S) is for
        # the last slots, not for the thousands of an outage, which a slow machine takes longer
        # than that to learn from.
        wait_for(lambda: read_json(stats / 'controller.json').get('records', 0)
                 >= read_json(world_stats)['episodes_done'] * 100, 120,
                 'the controller to catch up with the world', poll=0.2)
        stop_process(system.procs['world0'], 'world0')
        run, done = read_json(world_stats)['run'], read_json(world_stats)['episodes_done']
        seen = [-1, 0.0]
        ctrl_json = stats / 'controller.json'

        def settled() -> bool:
            # The backlog taken: a statistics file written 3 s after the last new record still
            # says the same count (its 1 Hz timer can run seconds late while the controller
            # takes a backlog and learns: 3 s of an unchanged file are not 3 s without records).
            n, written = read_json(ctrl_json).get('records', 0), ctrl_json.stat().st_mtime
            if n != seen[0]:
                seen[:] = [n, written]
                return False
            return written - seen[1] > 3.0
        wait_for(settled, 90, 'the controller to take the backlog', poll=0.5)
    finally:
        system.stop()
    _, x = read_experience(out / 'experience.uwx')
    mine = x['run'] == run
    keys = list(zip(x['episode'][mine].astype(int), x['slot'][mine].astype(int)))
    assert len(keys) == len(set(keys))  # exactly once
    want = {(e, t) for e in range(done) for t in range(100)}
    missing = sorted(want - set(keys))
    assert not missing, f'{len(missing)} slots missing, from {missing[:3]}'
    assert produced >= 300, produced  # the world did train on while the controller was down


@pytest.mark.slow
def test_controller_killed_and_restarted_resumes(domain, tmp_path):
    out, stats = tmp_path / 'run', tmp_path / 'stats'
    cfg = Config(params_file=TEST, policy='', experience='', train=True, sims=1, out=str(out),
                 stats_dir=str(stats), train_params=[*SMALL, 'episodes:=100000'],
                 controller_params=['checkpoint_every_s:=2.0', 'publish_every:=5'],
                 manager_params=['on_failure.controller:=continue'])  # restarted by hand
    cmds = commands(cfg)
    env = ros_env(domain)
    system = System(cmds, env, tmp_path / 'logs')
    ctrl_stats = stats / 'controller.json'
    try:
        wait_for(lambda: (out / 'checkpoint.pt').exists()
                 and read_json(ctrl_stats).get('version', 0) >= 3
                 and read_json(ctrl_stats).get('updates', 0) > 0, 150, 'a first checkpoint')
        time.sleep(1.0)
        ctrl = system.procs['controller']
        os.killpg(ctrl.pid, signal.SIGKILL)  # a crash: no last checkpoint
        ctrl.wait(10)
        v_killed = json.loads((out / 'version.json').read_text())['version']
        _, x = read_experience(out / 'experience.uwx')
        committed = len(x['slot'])

        log = open(tmp_path / 'logs' / 'controller2.log', 'w')
        system.procs['controller'] = subprocess.Popen(
            cmds['controller'], env=env, stdout=log, stderr=subprocess.STDOUT,
            start_new_session=True)
        st = wait_for(lambda: (lambda s: s if s.get('resumed') and s.get('version', 0) > v_killed
                               else None)(read_json(ctrl_stats)), 90, 'the restarted controller')
        assert st['transitions'] >= committed  # every committed record is in its buffer
        assert st['replayed_records'] > 0 or st['records'] >= committed
        wait_for(lambda: all(read_json(stats / f'sim0_uav{k}.json').get('policy_version', 0)
                             > v_killed for k in range(2)), 60,
                 'the agents to act with a version after the restart')

        # A restarted agent rejoins with the latest broadcast (latched).
        stop_process(system.procs['sim0_uav1'], 'sim0_uav1')
        (stats / 'sim0_uav1.json').unlink()
        system.procs['sim0_uav1'] = subprocess.Popen(
            cmds['sim0_uav1'], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
            start_new_session=True)
        wait_for(lambda: read_json(stats / 'sim0_uav1.json').get('policy_version', 0)
                 > v_killed, 60, 'the restarted agent to take the latest weights')

        # A restarted world rejoins: its new run's experience reaches the controller.
        stop_process(system.procs['world0'], 'world0')
        runs_before = set(read_experience(out / 'experience.uwx')[1]['run'].tolist())
        system.procs['world0'] = subprocess.Popen(
            cmds['world0'], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
            start_new_session=True)
        wait_for(lambda: set(read_experience(out / 'experience.uwx')[1]['run'].tolist())
                 - runs_before, 90, 'experience from the restarted world')
    finally:
        system.stop()
    text = (tmp_path / 'logs' / 'controller2.log').read_text()
    assert 'resumed run' in text


@pytest.mark.slow
def test_world_with_another_reward_is_refused(domain, tmp_path):
    out, stats = tmp_path / 'run', tmp_path / 'stats'
    cmds = commands(Config(params_file=TEST, policy='', experience='', train=True, sims=1,
                           out=str(out), stats_dir=str(stats),
                           train_params=[*SMALL, 'episodes:=100000'],
                           extra_world=['reward.xi2:=1.0e-06']))
    # A world that runs another reward than the controller's scenario: its experience refused.
    assert 'reward.xi2:=1.0e-06' in cmds['world0']
    system = System(cmds, ros_env(domain), tmp_path / 'logs')
    try:
        st = wait_for(lambda: (lambda s: s if s.get('refused', {}).get('/sim0', 0) > 50
                               else None)(read_json(stats / 'controller.json')), 120,
                      'refused experience')
        assert st['records'] == 0 and st['transitions'] == 0
    finally:
        system.stop()
    assert 'experience is refused' in (tmp_path / 'logs' / 'controller.log').read_text()


@pytest.mark.slow
def test_up_train_with_a_recipe_trains_the_choice_actor(domain, tmp_path):
    """`uav-wet up --train --recipe smoke`: the controller imitates the planner (a DAgger round)
    and fills its demonstration buffer before the first broadcast, then learns from the stream;
    the agents act with the broadcast choice actor (which reads team_state)."""
    out, stats = tmp_path / 'run', tmp_path / 'stats'
    cmd = [sys.executable, '-m', 'uav_wet.cli', 'up', '--train', '--sims', '1', '--recipe',
           'smoke', '--params-file', TEST, '--out', str(out), '--stats-dir', str(stats),
           '--log-dir', str(tmp_path / 'l'), '--train-param', 'episodes:=4']
    res = subprocess.run(cmd, env=ros_env(domain), capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stderr + (tmp_path / 'l' / 'controller.log').read_text()
    assert len((out / 'progress.csv').read_text().splitlines()) == 1 + 2
    assert len((out / 'imitation.csv').read_text().splitlines()) == 1 + 1
    config = json.loads((out / 'policy' / 'policy.json').read_text())
    assert config['actor']['kind'] == 'choice' and config['recipe'] == 'smoke'
    ctrl = read_json(stats / 'controller.json')
    assert ctrl['finished'] and ctrl['refused'] == {'/sim0': 0} and ctrl['updates'] > 0
    for k in range(2):
        agent = read_json(stats / f'sim0_uav{k}.json')
        assert agent['policy_version'] >= 2 and agent['weights_refused'] == 0
        assert agent['decisions'] > 0 and not agent['torch_imported']
