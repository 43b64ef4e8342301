"""The README's tour of a long-running realtime system with the ros2 command line, run as written
(marker ``ros_cli``): the launch in the background, each CLI command of :data:`TOUR` through
``sh -c`` in the repository root, and checks of its output and of the world's effect (the slot
rate changed, UAV 1 flew the commanded speed and heading, episodes followed each other, Ctrl-C
stopped everything cleanly).

Needs ``ros2`` on PATH (a ROS 2 install; here ``make ros2cli`` and ``. .ros2cli/env.sh``); skipped
without it. Own ROS_DOMAIN_ID, localhost-only discovery, every process in its own session.
"""
from __future__ import annotations

import itertools
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import time

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.ros_cli, pytest.mark.skipif(
    shutil.which('ros2') is None,
    reason='the ros2 command line is not on PATH (a ROS 2 install has it; here: make ros2cli, '
           'then . .ros2cli/env.sh)')]

REPO = Path(__file__).resolve().parents[1]
_domains = itertools.count()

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


@pytest.fixture
def env() -> dict[str, str]:
    d = (os.getpid() + 13 * next(_domains) + 80) % 100 + 101  # 101..200
    return {**os.environ, 'ROS_DOMAIN_ID': str(d), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'PYTHONUNBUFFERED': '1'}


class Shell:
    """The tour's commands as a user types them (``sh -c`` in the repository root); background
    ones in their own session, stopped as a terminal's Ctrl-C does (SIGINT to the group)."""

    def __init__(self, env: dict[str, str], tmp: Path):
        self.env, self.tmp = env, tmp
        self.bg: list[subprocess.Popen] = []

    def run(self, text: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
        return subprocess.run(['sh', '-c', text], env=self.env, cwd=REPO, capture_output=True,
                              text=True, timeout=timeout)

    def start(self, text: str, name: str) -> subprocess.Popen:
        out = open(self.tmp / f'{name}.log', 'w')
        # exec: the command is the group's leader's process, as in a terminal's foreground
        proc = subprocess.Popen(['sh', '-c', f'exec {text}'], env=self.env, cwd=REPO, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)
        proc.log_path = out.name
        out.close()
        self.bg.append(proc)
        return proc

    @staticmethod
    def log(proc: subprocess.Popen) -> str:
        return Path(proc.log_path).read_text()

    @staticmethod
    def ctrl_c(proc: subprocess.Popen, timeout: float = 15.0) -> int:
        os.killpg(proc.pid, signal.SIGINT)
        return proc.wait(timeout)

    def wait_log(self, proc: subprocess.Popen, pattern: str, timeout: float) -> re.Match:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = re.search(pattern, self.log(proc))
            if m:
                return m
            assert proc.poll() is None, f'exited {proc.returncode}:\n{self.log(proc)}'
            time.sleep(0.1)
        raise AssertionError(f'no {pattern!r} within {timeout} s:\n{self.log(proc)}')

    def close(self) -> None:
        self.run('ros2 daemon stop', timeout=30)  # this domain's graph daemon goes too
        for proc in self.bg:
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGINT)
                    proc.wait(10)
                except (ProcessLookupError, subprocess.TimeoutExpired):
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()


@pytest.fixture
def sh(env, tmp_path):
    s = Shell(env, tmp_path)
    yield s
    s.close()


def numbers(text: str) -> list[float]:
    return [float(v) for v in re.findall(r'-?\d+(?:\.\d*)?(?:e[-+]?\d+)?', text)]


def rate(sh: Shell, command: str, name: str, seconds: float = 4.0) -> float:
    """The last ``average rate`` of ``ros2 topic hz`` run for ``seconds``, then Ctrl-C."""
    hz = sh.start(command, name)
    time.sleep(seconds)
    assert Shell.ctrl_c(hz) == 0, sh.log(hz)
    found = re.findall(r'average rate: ([\d.]+)', sh.log(hz))
    assert found, sh.log(hz)
    return float(found[-1])


def test_the_realtime_tour_runs_as_written(sh):
    launch, node_list, echo, hz, set_rate, set_seed, pub = commands()
    system = sh.start(launch, 'launch')
    sh.wait_log(system, r'first command \(slot 0\)', 60)

    end = time.monotonic() + 30  # the first call starts the CLI's daemon, which discovers
    while not {'/world_sim', '/uav0/uav_agent'} <= set(sh.run(node_list).stdout.split()):
        assert time.monotonic() < end, sh.run(node_list)
        time.sleep(0.5)

    r = sh.run(echo)
    assert r.returncode == 0 and len(numbers(r.stdout)) == 3, r  # the 3 devices' HoE

    assert 8.0 < rate(sh, hz, 'hz10') < 12.0  # 10 slots/s

    r = sh.run(set_rate)
    assert 'Set parameter successful' in r.stdout, r
    r = sh.run(set_seed)
    assert 'read-only' in (r.stdout + r.stderr), r
    sh.wait_log(system, r'rate is now 5 slots/s', 10)
    assert 4.0 < rate(sh, hz, 'hz5') < 6.0  # the world's effect: 5 slots/s

    steer = sh.start(pub, 'pub')
    sh.wait_log(steer, r'publishing #3:', 30)
    time.sleep(1.0)  # a few slots with the hand command
    r = sh.run('ros2 topic echo --once /global/action std_msgs/msg/Float64MultiArray '
               '--field data')
    assert r.returncode == 0, r
    applied = numbers(r.stdout)[3:]  # per UAV: speed, heading, wet_raw, substituted
    assert applied[4:8] == [7.5, 0.5, 1.0, 0.0], applied  # UAV 1 flies the hand command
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
