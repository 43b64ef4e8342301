"""Fixtures shared by the test modules: a ROS domain of each test's own (loopback discovery),
the node processes a test starts (stopped with SIGINT at its end), and an rclpy probe node in
that domain. Helpers that are not fixtures: tests/support.py."""
from __future__ import annotations

import itertools
import os
from pathlib import Path
import subprocess

import pytest
from support import Procs, Shell

_domains = itertools.count()


@pytest.fixture
def domain(monkeypatch) -> int:
    """A ROS domain of this test alone, for its nodes and for rclpy in this process."""
    d = (os.getpid() + 7 * next(_domains)) % 100 + 1  # 1..100; the ros2 CLI tests use 101..
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', str(d))
    return d


@pytest.fixture
def procs(domain, tmp_path):
    p = Procs(domain, tmp_path)
    yield p
    p.close()


@pytest.fixture
def probe(domain):
    """An rclpy node in this test's domain, with its own context and executor."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('test_probe', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    yield node, ex
    ex.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)


@pytest.fixture
def cli_env() -> dict[str, str]:
    """The environment of a test that drives the ros2 CLI: a domain of its own, 101..200,
    apart from the rclpy tests' 1..100."""
    d = (os.getpid() + 11 * next(_domains) + 50) % 100 + 101
    return {**os.environ, 'ROS_DOMAIN_ID': str(d), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'PYTHONUNBUFFERED': '1'}


@pytest.fixture
def sh(cli_env, tmp_path):
    """Commands as a user types them (support.Shell); what is still running stops at the end."""
    s = Shell(cli_env, tmp_path)
    yield s
    s.close()


@pytest.fixture
def small_disk(tmp_path):
    """``small_disk(size) -> folder``: a tmpfs of ``size`` (e.g. '96k') mounted for the test
    (unmounted after it), to fill; the test skips, saying why, where none can be mounted."""
    mounted: list[Path] = []

    def mount(size: str) -> Path:
        disk = tmp_path / f'disk{len(mounted)}'
        disk.mkdir()
        r = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs', str(disk)],
                           capture_output=True, text=True)
        if r.returncode != 0:
            pytest.skip(f'no tmpfs to fill here: {r.stderr.strip()}')
        mounted.append(disk)
        return disk
    yield mount
    for disk in mounted:
        subprocess.run(['umount', '-l', str(disk)], capture_output=True)
