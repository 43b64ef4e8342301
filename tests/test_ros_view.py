"""The live view over ROS 2: ``uav-wet up --view`` starts the ``viz`` node beside a running world;
a Foxglove WebSocket client gets the scene, the page's state and the raw topics, and the page in
headless Chromium shows the live episode (real nodes, loopback, own ROS_DOMAIN_ID)."""
from __future__ import annotations

import json
import os
from pathlib import Path
import re
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from view_support import browser_page, CHROMIUM, Client, open_and_time, png

pytestmark = pytest.mark.ros
REPO = Path(__file__).resolve().parents[1]
TEST = str(REPO / 'params' / 'paper_test.yaml')


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def live_domain() -> int:
    return os.getpid() % 90 + 5


@pytest.fixture
def live_system(tmp_path):
    """`uav-wet up --view` of a realtime world (10 slots/s, greedy): yields (ws port, page
    port, log dir); stopped with SIGINT at the end."""
    ws, page = free_port(), free_port()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(live_domain()))
    logs = tmp_path / 'logs'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'uav_wet.cli', 'up', '--params-file', TEST, '--policy', 'greedy',
         '--mode', 'realtime', '--world-param', 'rate:=10.0', '--experience', '', '--view',
         '--view-port', str(ws), '--page-port', str(page), '--log-dir', str(logs)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        viz = logs / 'viz.log'
        world = logs / 'world.log'
        # the viz node ready, and the world active (brought up by the system manager): a
        # process that publishes before the world does would be the publisher trusted
        while 'live view: open' not in (viz.read_text() if viz.exists() else '') or \
                '[world_sim]: active' not in (world.read_text() if world.exists() else ''):
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, 'the viz node or the world did not start'
            time.sleep(0.2)
        yield ws, page, logs
    finally:
        os.kill(proc.pid, signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            raise
        assert proc.returncode == 0, err
        assert 'Traceback' not in (logs / 'viz.log').read_text()


def test_a_websocket_client_gets_the_scene_state_and_raw_topics(live_system):
    ws_port, _, logs = live_system
    client = Client(ws_port)
    client.wait_for('/view/state', '/view/scene', '/global/observation', timeout=10.0)
    raw = client.channels['/global/observation']
    assert (raw['encoding'], raw['schemaEncoding'], raw['schemaName']) == \
        ('cdr', 'ros2msg', 'std_msgs/msg/Float64MultiArray')
    client.subscribe((1, '/view/state'), (2, '/view/scene'), (3, '/global/observation'))
    got: dict[int, list[bytes]] = {1: [], 2: [], 3: []}
    end = time.monotonic() + 5.0
    while time.monotonic() < end and not (len(got[1]) >= 3 and got[2] and got[3]):
        if (m := client.poll(0.1)) is not None:
            got[m[0]].append(m[2])
    assert len(got[1]) >= 3 and got[2] and got[3], {k: len(v) for k, v in got.items()}
    states = [json.loads(b) for b in got[1]]
    slots = [s['slot'] for s in states]
    assert slots == sorted(slots) or 0 in slots  # the world moves on (a new episode restarts)
    assert len(states[-1]['uavs']) == 2 and len(states[-1]['devices']) == 3
    run = int(re.search(r'run (\d+)', (logs / 'world.log').read_text()).group(1))
    assert states[-1]['run'] == run


def test_oversized_and_malformed_maps_are_neither_shown_nor_forwarded(live_system):
    """#12, part 1: a device map of 2 MB and one of the wrong layout, from another process,
    are refused (the large one before it is deserialized) and not forwarded (counted in the viz
    node's log, throttled); the world's own map still reaches the client."""
    import rclpy
    from std_msgs.msg import Float64MultiArray

    from uav_wet_ros.wire.arrays import tagged_array
    from uav_wet_ros.wire.topics import qos_latched
    ws_port, _, logs = live_system
    client = Client(ws_port)
    client.wait_for('/iot/positions', timeout=10.0)
    client.subscribe((1, '/iot/positions'))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=live_domain())
    node = rclpy.create_node('forger', context=ctx)
    try:
        pub = node.create_publisher(Float64MultiArray, '/iot/positions', qos_latched())
        end = time.monotonic() + 10
        while not pub.get_subscription_count() and time.monotonic() < end:
            time.sleep(0.05)
        pub.publish(tagged_array((1, 0, 0), np.zeros((125_000, 2)), ('device', 'xy')))  # 2 MB
        viz_log, end = logs / 'viz.log', time.monotonic() + 10  # taken before the next one
        while 'oversized' not in viz_log.read_text() and time.monotonic() < end:
            time.sleep(0.05)
        pub.publish(tagged_array((1, 0, 0), np.zeros((2, 2)), ('device', 'xy')))  # not 3 x 2
        got: list[bytes] = []
        start = time.monotonic()  # the world's next map comes with its next episode (10 s)
        while time.monotonic() < start + 15.0 and not (got and time.monotonic() > start + 1.0):
            if (m := client.poll(0.1)) is not None:
                got.append(m[2])
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    from rclpy.serialization import deserialize_message
    assert got and max(len(b) for b in got) < 1500, [len(b) for b in got]
    assert all(len(deserialize_message(b, Float64MultiArray).data) == 3 + 2 * 3 for b in got)
    assert 'oversized iot/positions ignored (1 so far)' in (logs / 'viz.log').read_text()


@pytest.mark.skipif(not CHROMIUM.exists(), reason=f'no browser at {CHROMIUM}')
def test_the_page_shows_the_running_world_in_a_browser(live_system, tmp_path):
    _, page_port, _ = live_system
    with browser_page() as page:
        shown = open_and_time(page, f'http://127.0.0.1:{page_port}/')
        canvas = page.locator('canvas')
        first = canvas.screenshot()
        slot_a = page.evaluate('window.uavWetView.last.slot')
        time.sleep(1.0)  # 10 slots
        second = canvas.screenshot()
        slot_b = page.evaluate('window.uavWetView.last.slot')
    (tmp_path / 'page_1.png').write_bytes(first)
    (tmp_path / 'page_2.png').write_bytes(second)
    assert shown < 2.0, f'the page took {shown:.2f} s to show the live episode'
    assert slot_a != slot_b
    a, b = png(first), png(second)
    assert len({tuple(c) for c in a.reshape(-1, 3)[::7]}) > 20, 'the canvas looks blank'
    assert np.any(np.all(np.abs(a.astype(int) - (51, 102, 255)) <= 12, axis=-1)), 'no UAV'
    assert np.count_nonzero(np.any(a != b, axis=-1)) > 100, 'nothing moved between the shots'


def test_viz_on_a_port_in_use_is_a_one_line_error():
    from uav_wet_ros.system.supervisor import executable
    with socket.socket() as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen()
        port = busy.getsockname()[1]
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   ROS_DOMAIN_ID=str(os.getpid() % 90 + 6))
        res = subprocess.run([str(executable('viz')), '--ros-args', '--params-file', TEST, '-p',
                              f'port:={port}'], env=env, capture_output=True, text=True,
                             timeout=60)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and 'viz: cannot listen on' in lines[0], res.stderr


@pytest.mark.skipif(not CHROMIUM.exists(), reason=f'no browser at {CHROMIUM}')
def test_the_page_draws_the_devices_while_the_world_waits_at_slot_0(tmp_path):
    """A lockstep world with no agent holds slot 0 (it waits startup_timeout s for them): a page
    opened then draws the area and the devices of the latched iot/positions (and the UAVs, if
    the viz node got slot 0's observation), not a blank canvas."""
    from uav_wet.params import load_params
    from uav_wet_ros.system.supervisor import executable
    ws, page_port = free_port(), free_port()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(os.getpid() % 90 + 8))
    procs = []
    for name, extra in (('viz', ['-p', f'port:={ws}', '-p', f'page_port:={page_port}']),
                        ('world_sim', ['-p', 'startup_timeout:=120.0'])):
        log = open(tmp_path / f'{name}.log', 'w')
        procs.append(subprocess.Popen([str(executable(name)), '--ros-args', '--params-file', TEST,
                                       *extra], env=env, stdout=log, stderr=subprocess.STDOUT,
                                      start_new_session=True))
        log.close()
    try:
        viz_log, end = tmp_path / 'viz.log', time.monotonic() + 60
        while 'live view: open' not in viz_log.read_text():
            assert procs[0].poll() is None and time.monotonic() < end, viz_log.read_text()
            time.sleep(0.2)
        with browser_page() as page:
            page.goto(f'http://127.0.0.1:{page_port}/')
            page.wait_for_function('window.uavWetView && window.uavWetView.frames > 0 && '
                                   'window.uavWetView.last.devices.length > 0', timeout=15000)
            shot = png(page.locator('canvas').screenshot())
            last = page.evaluate('window.uavWetView.last')
            status = page.locator('#status').text_content()
    finally:
        for proc in procs:
            os.killpg(proc.pid, signal.SIGINT)
        for proc in procs:
            assert proc.wait(30) == 0, (tmp_path / 'world_sim.log').read_text()
    world_log = (tmp_path / 'world_sim.log').read_text()
    assert 'no command for slot 0' not in world_log  # still held at slot 0
    params = load_params(TEST)
    assert status == 'live' and last['slot'] in (-1, 0), last
    assert len(last['devices']) == params.scenario.n_devices
    device = np.all(np.abs(shot.astype(int) - (255, 230, 0)) <= 40, axis=-1) | \
        np.all(np.abs(shot.astype(int) - (26, 204, 51)) <= 12, axis=-1)
    assert np.count_nonzero(device) > 20 * params.scenario.n_devices, 'no device drawn'
    if last['slot'] == 0:  # slot 0's observation came: its UAVs are drawn, named
        assert [u['label'] for u in last['uavs']] == ['UAV-1 (/uav0)', 'UAV-2 (/uav1)']
