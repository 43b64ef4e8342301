"""The README's tour of a long-running realtime system with the ros2 command line, run as written
(marker ``ros_cli``): the launch in the background, each CLI command of :data:`TOUR` through
``sh -c`` in the repository root, and checks of its output and of the world's effect (the slot
rate changed, UAV 1 flew the commanded speed and heading, episodes followed each other, Ctrl-C
stopped everything cleanly).

Needs ``ros2`` on PATH (a ROS 2 install; here ``make ros2cli`` and ``. .ros2cli/env.sh``); skipped
without it. Own ROS_DOMAIN_ID, localhost-only discovery, every process in its own session.
"""
from __future__ import annotations

from pathlib import Path
import re
import shutil
import time

import pytest
from support import numbers, Shell

pytestmark = [pytest.mark.ros, pytest.mark.ros_cli, pytest.mark.skipif(
    shutil.which('ros2') is None,
    reason='the ros2 command line is not on PATH (a ROS 2 install has it; here: make ros2cli, '
           'then . .ros2cli/env.sh)')]

REPO = Path(__file__).resolve().parents[1]

# The tour as the README shows it, between its tour markers: '#' lines are comments, the
# others commands.
def readme_tour() -> str:
    text = (REPO / 'README.md').read_text()
    begin, end = text.index('<!-- tour:begin -->'), text.index('<!-- tour:end -->')
    block = text[begin:end].split('```')
    assert len(block) == 3, 'the README tour is one fenced block between its markers'
    return block[1].lstrip('\n')


TOUR = readme_tour()



def commands() -> list[str]:
    """The tour's commands, each as the shell reads it (a line ending in \\ goes on)."""
    text = '\n'.join(line for line in TOUR.splitlines() if not line.startswith('#'))
    return [c.strip() for c in text.replace('\\\n', ' ').splitlines() if c.strip()]


def rate(sh: Shell, command: str, name: str, seconds: float = 4.0) -> float:
    """The last ``average rate`` of ``ros2 topic hz`` run for ``seconds``, then Ctrl-C."""
    hz = sh.type_bg(command, name)
    time.sleep(seconds)
    assert Shell.ctrl_c(hz) == 0, sh.log(hz)
    found = re.findall(r'average rate: ([\d.]+)', sh.log(hz))
    assert found, sh.log(hz)
    return float(found[-1])


def test_the_realtime_tour_runs_as_written(sh):
    launch, node_list, state, health, echo, hz, set_rate, set_seed, pub = commands()
    system = sh.type_bg(launch, 'launch')
    sh.wait_log(system, r'first command \(slot 0\)', 60)

    end = time.monotonic() + 30  # the first call starts the CLI's daemon, which discovers
    while not {'/world_sim', '/uav0/uav_agent'} <= set(sh.type(node_list).stdout.split()):
        assert time.monotonic() < end, sh.type(node_list)
        time.sleep(0.5)

    r = sh.type(state)  # the daemon may list the node before its services: typed again
    while r.returncode != 0 and 'Node not found' in r.stderr and time.monotonic() < end:
        time.sleep(0.5)
        r = sh.type(state)
    assert r.returncode == 0 and r.stdout.startswith('active'), r
    r = sh.type(health)
    assert r.returncode == 0 and 'level:' in r.stdout and 'key: pid' in r.stdout, r

    r = sh.type(echo)
    assert r.returncode == 0 and len(numbers(r.stdout)) == 3, r  # the 3 devices' HoE

    assert 8.0 < rate(sh, hz, 'hz10') < 12.0  # 10 slots/s

    r = sh.type(set_rate)
    assert 'Set parameter successful' in r.stdout, r
    r = sh.type(set_seed)
    assert 'read-only' in (r.stdout + r.stderr), r
    sh.wait_log(system, r'rate is now 5 slots/s', 10)
    assert 4.0 < rate(sh, hz, 'hz5') < 6.0  # the world's effect: 5 slots/s

    steer = sh.type_bg(pub, 'pub')
    sh.wait_log(steer, r'publishing #3:', 30)
    # The pub's own participant is discovered within a few seconds (longer on a loaded
    # machine); from then on UAV 1 flies the hand command in every slot.
    end, seen = time.monotonic() + 30, []
    while True:
        r = sh.type('ros2 topic echo --once /global/action std_msgs/msg/Float64MultiArray '
                    '--field data')
        assert r.returncode == 0, r
        applied = numbers(r.stdout)[3:]  # per UAV: speed, heading, wet_raw, substituted
        seen.append(applied[4:8])
        if applied[4:8] == [7.5, 0.5, 1.0, 0.0]:  # UAV 1 flies the hand command
            break
        assert applied[4:8] == [0.0, 0.0, -1.0, 1.0], seen  # or, not matched yet, hovers
        assert time.monotonic() < end, seen
    Shell.ctrl_c(steer)  # the CLI's own status for an interrupted pub (2)
    assert 'Traceback' not in sh.log(steer) and 'incompatible' not in sh.log(steer).lower(), \
        sh.log(steer)

    # a long-running system: episodes follow each other (none stops it)
    sh.wait_log(system, r'episode 1 \(seed 1\) done', 90)
    assert system.poll() is None, sh.log(system)

    assert Shell.ctrl_c(system, 30) == 0, sh.log(system)
    log = sh.log(system)
    assert 'Traceback' not in log and 'process has died' not in log, log
    assert 'incompatible' not in log.lower(), log
    assert not list(REPO.glob("''*")) and not list(REPO.glob('""*'))
