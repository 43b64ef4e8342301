"""Every stop works: a supervisor killed or hung up leaves no node behind, a node whose
callback thread is stuck still leaves on SIGTERM within its deadline, and a system that cannot
run (a damaged policy) is refused before any process starts."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip('rclpy')

from support import alive, children, TEST, wait_for  # noqa: E402

pytestmark = pytest.mark.ros


def _up(tmp_path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'uav_wet.cli', 'up', '--params-file', TEST,
                             '--log-dir', str(tmp_path / 'logs'), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


@pytest.mark.parametrize('sig', ['SIGKILL', 'SIGHUP'])
def test_a_killed_or_hung_up_supervisor_leaves_no_node(domain, tmp_path, sig):
    """``uav-wet up`` with a recording controller, then SIGKILL (nothing of the supervisor
    runs: its children get their parent-death signal) or SIGHUP (a closed terminal: a stop):
    no node is alive 15 s later."""
    up = _up(tmp_path, '--policy', 'greedy', '--mode', 'realtime',
             '--experience', str(tmp_path / 'x.uwx'))
    try:
        wait_for(lambda: len(children(up.pid)) == 5, 30, 'the 5 nodes (with the manager)')
        nodes = children(up.pid)
        wait_for(lambda: 'first command' in (tmp_path / 'logs' / 'uav1.log').read_text(), 60,
                 "UAV 1's first command")
        os.kill(up.pid, getattr(signal, sig))
        up.wait(20)
        end = time.monotonic() + 15.0
        while time.monotonic() < end and any(alive(p) for p in nodes):
            time.sleep(0.2)
        left = [p for p in nodes if alive(p)]
    finally:
        for p in children(up.pid) + [p for p in locals().get('nodes', []) if alive(p)]:
            os.kill(p, signal.SIGKILL)
    assert not left, (left, [f.read_text()[-2000:] for f in (tmp_path / 'logs').iterdir()])


def test_a_node_whose_callback_thread_is_stuck_stops_within_its_deadline(procs):
    """A world whose callback thread blocks for good (the test hook UAV_WET_TEST_HANG_AFTER_S,
    as a callback stuck in the middleware would): SIGTERM still ends it, within the stop
    deadline (UAV_WET_STOP_DEADLINE_S, 3 s here), with status 3 and one line saying so."""
    from uav_wet_ros.node import DEADLINE_ENV, DEADLINE_STATUS, HANG_ENV

    procs.env.update({HANG_ENV: '1.0', DEADLINE_ENV: '3.0'})
    world = procs.start('world_sim', '--params-file', TEST, '-p', 'mode:=realtime')
    wait_for(lambda: 'blocks in 1 s' in procs.log(world), 60, 'the world')
    time.sleep(2.0)  # blocked
    sent = time.monotonic()
    os.kill(world.pid, signal.SIGTERM)
    code = world.wait(15)
    took = time.monotonic() - sent
    assert code == DEADLINE_STATUS, procs.log(world)
    assert 2.5 <= took <= 5.0, took
    assert 'did not stop within 3 s of SIGTERM' in procs.log(world), procs.log(world)


def test_a_node_stops_when_its_parent_is_gone(procs, tmp_path):
    """A node started by a process that dies without stopping it (SIGKILL to the shell that
    started it) sees that it was reparented and stops cleanly (exit 0), as after SIGINT."""
    from uav_wet_ros.system.supervisor import executable

    pid_file = tmp_path / 'world.pid'
    log = tmp_path / 'world.log'
    shell = subprocess.Popen(['sh', '-c', f'{executable("world_sim")} --ros-args --params-file '
                              f'{TEST} -p mode:=realtime > {log} 2>&1 & echo $! > {pid_file}; '
                              'wait'], env=procs.env, start_new_session=True)
    wait_for(lambda: 'realtime world' in (log.read_text() if log.exists() else ''), 60,
             'the world')
    world = int(pid_file.read_text())
    shell.kill()
    shell.wait(10)
    end = time.monotonic() + 15.0
    while time.monotonic() < end and alive(world):
        time.sleep(0.2)
    if alive(world):
        os.kill(world, signal.SIGKILL)
        pytest.fail(f'the world outlived its parent by 15 s:\n{log.read_text()}')
    assert 'parent exited: stopping' in log.read_text(), log.read_text()


def test_up_refuses_a_damaged_policy_before_any_node_starts(tmp_path):
    """``uav-wet up`` with a policy whose weights were altered: the one-line error of
    ``uav-wet evaluate``, exit 2, within seconds, and no node started (no log written)."""
    import shutil

    from support import REPO

    policy = tmp_path / 'policy'
    shutil.copytree(REPO / 'policies' / 'paper_test', policy)
    weights = policy / 'actor.safetensors'
    data = bytearray(weights.read_bytes())
    data[len(data) // 2] ^= 0xFF
    weights.write_bytes(bytes(data))
    up = _up(tmp_path, '--policy', str(policy), '--exit-after-episode')
    out, _ = up.communicate(timeout=60)
    assert up.returncode == 2, out
    assert 'do not match their tensors_sha256' in out and 'Traceback' not in out, out
    assert not (tmp_path / 'logs').exists(), list((tmp_path / 'logs').iterdir())
    ev = subprocess.run([sys.executable, '-m', 'uav_wet.cli', 'evaluate', '--params', TEST,
                         '--policy', str(policy)], capture_output=True, text=True, timeout=60)
    assert ev.returncode == 2
    assert ev.stderr.strip().splitlines()[-1].split('error: ', 1)[1] in out, (ev.stderr, out)
