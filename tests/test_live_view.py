"""The DDS-free live view (uav_wet_ros.view.live_view): its Foxglove WebSocket channels as a plain
WebSocket client sees them, the forwarded CDR messages, the HTTP server, the page in a real
headless browser (Debian's chromium) and freeing the ports on stop. No ROS nodes."""
from __future__ import annotations

import json
import math
from pathlib import Path
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
from view_support import browser_page, CHROMIUM, Client, open_and_time, png

from uav_wet.params import load_params
from uav_wet_ros.view import live_view as lv

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def params():
    return load_params(ROOT / 'params' / 'paper_train.yaml')


@pytest.fixture
def view(params):
    with lv.LiveView(params, port=0, http_port=0) as v:
        yield v


def slot_state(params, t: int = 3) -> dict:
    """A slot's state with recognisable numbers: UAVs on a circle, heading along it."""
    s = params.scenario
    U, n_devices = s.n_uavs, s.n_devices
    angle = 2 * math.pi * np.arange(U) / U + 0.1 * t
    cx, cy = s.area[0] / 2, s.area[1] / 2
    return {'run': 2, 'episode': 5, 'slot': t,
            'uav_xy': np.stack([cx + 120 * np.cos(angle), cy + 120 * np.sin(angle)], axis=1),
            'heading': angle + math.pi / 2, 'wet': np.arange(U) % 2 == 0,
            'uav_battery': np.linspace(30_000.0, 140_000.0, U),
            'hoe': np.arange(n_devices, dtype=float) * 2.0,
            'device_battery': np.linspace(1.0, 15.0, n_devices)}


def device_map(params) -> np.ndarray:
    n, (W, L) = params.scenario.n_devices, params.scenario.area
    return np.stack([np.linspace(0.15, 0.85, n) * W, np.linspace(0.8, 0.2, n) * L], axis=1)


def test_state_and_scene_reach_a_websocket_client(view, params):
    client = Client(view.port)
    client.wait_for(lv.STATE_TOPIC, lv.SCENE_TOPIC)
    assert client.ops[0] == 'serverInfo'
    scene = client.channels[lv.SCENE_TOPIC]
    assert scene['schemaName'] == 'foxglove.SceneUpdate' and scene['schema']
    assert client.channels[lv.STATE_TOPIC]['encoding'] == 'json'
    assert json.loads(client.channels[lv.STATE_TOPIC]['schema'])['title'] == 'uav_wet.LiveState'
    client.subscribe((1, lv.STATE_TOPIC), (2, lv.SCENE_TOPIC))
    view.devices(device_map(params))
    st = slot_state(params)
    start = time.monotonic()
    got = client.collect(lambda: view.slot(**st), {1, 2})
    assert time.monotonic() - start < 2.0
    state = json.loads(got[1][1])
    assert (state['run'], state['episode'], state['slot']) == (2, 5, 3)
    assert state['n_slots'] == params.scenario.n_slots
    np.testing.assert_allclose([[u['x'], u['y']] for u in state['uavs']], st['uav_xy'])
    assert [u['wet'] for u in state['uavs']] == st['wet'].tolist()
    np.testing.assert_allclose(state['hoe'], st['hoe'])
    np.testing.assert_allclose(state['devices'], device_map(params))
    assert state['satisfied'] == int(np.sum(st['device_battery'] >= 10.0))
    assert state['charging_radius'] > 0 and len(state['trails'][0]) >= 1
    assert len(got[2][1]) > 100  # a protobuf SceneUpdate with all its entities
    client.ws.close()


def test_trails_reset_when_the_episode_changes(view, params):
    client = Client(view.port)
    client.wait_for(lv.STATE_TOPIC)
    client.subscribe((1, lv.STATE_TOPIC))
    st = slot_state(params)
    client.collect(lambda: view.slot(**st), {1})
    for t in range(5):
        view.slot(**slot_state(params, t))
    got = client.collect(lambda: view.slot(**{**st, 'episode': 6}), {1})
    assert len(json.loads(got[1][1])['trails'][0]) <= 2
    client.ws.close()


def test_raw_forwards_cdr_bytes_with_a_ros2msg_schema(view):
    from rosbags.typesys import get_typestore, Stores
    ts = get_typestore(Stores.ROS2_KILTED)
    msgtype = 'std_msgs/msg/Float64MultiArray'
    M, Layout = ts.types[msgtype], ts.types['std_msgs/msg/MultiArrayLayout']
    msg = M(layout=Layout(dim=[], data_offset=0), data=np.array([1.0, 2.5, 4.0]))
    data = bytes(ts.serialize_cdr(msg, msgtype))
    client = Client(view.port)
    client.wait_for(lv.STATE_TOPIC)
    view.raw('/iot/hoe', msgtype, data, 123_456_789)
    client.wait_for('/iot/hoe')
    ch = client.channels['/iot/hoe']
    assert (ch['encoding'], ch['schemaEncoding'], ch['schemaName']) == ('cdr', 'ros2msg', msgtype)
    assert ch['schema'] == ts.generate_msgdef(msgtype, ros_version=2)[0]
    client.subscribe((7, '/iot/hoe'))
    got = client.collect(lambda: view.raw('/iot/hoe', msgtype, data, 123_456_789), {7})
    assert got[7] == (123_456_789, data)
    assert len(view._raw) == 1  # one cached channel per topic
    client.ws.close()


def get(url: str) -> tuple[int, str, bytes]:
    with urllib.request.urlopen(url, timeout=2) as r:
        return r.status, r.headers['Content-Type'], r.read()


def test_http_serves_the_page_and_the_layout(view):
    for path in ('', 'index.html', 'index.html?ws=1234'):
        status, kind, body = get(view.url + path)
        assert status == 200 and kind.startswith('text/html')
        page = body.decode()
        assert f"'{view.port}'" in page and lv.WS_PORT_PLACEHOLDER not in page
    assert 'src="http' not in page and 'href="http' not in page and '<link' not in page
    assert '<script src' not in page and '//cdn' not in page and '@import' not in page
    status, kind, body = get(view.url + 'layout.json')
    assert status == 200 and kind == 'application/json'
    assert json.loads(body) == json.loads(lv.LAYOUT.read_text())
    with pytest.raises(urllib.error.HTTPError) as err:
        get(view.url + 'nope')
    assert err.value.code == 404


def test_the_layout_shows_the_views_topics():
    layout = json.loads(lv.LAYOUT.read_text())
    assert {'configById', 'globalVariables', 'userNodes', 'layout'} <= layout.keys()

    def leaves(node) -> list[str]:
        return [node] if isinstance(node, str) else leaves(node['first']) + leaves(node['second'])

    panels = leaves(layout['layout'])
    assert sorted(panels) == sorted(layout['configById'])
    kinds = {p.split('!')[0]: layout['configById'][p] for p in panels}
    assert kinds['3D']['followTf'] == lv.FRAME and lv.SCENE_TOPIC in kinds['3D']['topics']
    assert all(s['value'].startswith(lv.STATE_TOPIC + '.') for s in kinds['Plot']['paths'])
    assert kinds['RawMessages']['topicPath'] == lv.STATE_TOPIC


def test_the_module_imports_without_ros():
    code = ('import sys, uav_wet_ros.view.live_view; '
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'std_msgs', 'geometry_msgs', 'visualization_msgs')))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, timeout=30)
    assert out.stdout.strip() == '[]'


def test_the_colours_are_those_of_the_rviz_markers():
    pytest.importorskip('visualization_msgs.msg', reason='ROS message types not installed')
    from uav_wet_ros.world import display
    for name in ('FRAME', 'HOE_RED', 'SATISFIED', 'UAV', 'DISC'):
        assert getattr(lv, name) == getattr(display, name), name
    assert lv.hoe_rgba(3.0, 12.0, 10.0) == display.SATISFIED
    assert lv.hoe_rgba(20.0, 1.0, 10.0) == (1.0, 0.0, 0.0, 1.0)


def test_stop_frees_the_ports(params):
    first = lv.LiveView(params, port=0, http_port=0)
    first.start()
    ports = first.port, first.http_port
    assert 0 not in ports and ports[0] != ports[1]
    client = Client(first.port)  # a client connected when the servers stop
    get(first.url)
    first.stop()
    first.stop()  # idempotent
    client.ws.close()
    with lv.LiveView(params, port=ports[0], http_port=ports[1]) as second:
        assert (second.port, second.http_port) == ports
        assert get(second.url)[0] == 200


@pytest.mark.skipif(not CHROMIUM.exists(), reason=f'no browser at {CHROMIUM}')
def test_the_page_shows_the_live_episode_in_a_browser(view, params, tmp_path):
    view.devices(device_map(params))
    views = [view]  # the world feeds the latest
    stop = threading.Event()

    def world() -> None:  # a slot every 50 ms, the UAVs moving along a circle
        t = 0
        while not stop.is_set():
            views[-1].slot(**slot_state(params, t % params.scenario.n_slots))
            t += 1
            stop.wait(0.05)

    sim = threading.Thread(target=world, daemon=True)
    sim.start()
    try:
        with browser_page() as page:
            shown = open_and_time(page, view.url)
            canvas = page.locator('canvas')
            first = canvas.screenshot()
            time.sleep(0.5)
            second = canvas.screenshot()
            status = page.locator('#status').text_content()
            last = page.evaluate('window.uavWetView.last')
            # The servers go away and come back on the same ports: the page reconnects.
            view.stop()
            page.wait_for_function(
                "document.getElementById('status').textContent !== 'live'", timeout=2000)
            frames = page.evaluate('window.uavWetView.frames')
            views.append(lv.LiveView(params, port=view.port, http_port=view.http_port))
            views[-1].start()
            views[-1].devices(device_map(params))
            page.wait_for_function(f'window.uavWetView.frames > {frames}', timeout=3000)
            assert page.locator('#status').text_content() == 'live'
    finally:
        stop.set()
        sim.join()
        views[-1].stop()
    (tmp_path / 'live_view_1.png').write_bytes(first)
    (tmp_path / 'live_view_2.png').write_bytes(second)
    assert shown < 2.0, f'the page took {shown:.2f} s to show the episode'
    assert status == 'live'
    assert last['episode'] == 5 and len(last['uavs']) == params.scenario.n_uavs
    a, b = png(first), png(second)
    colours = {tuple(c) for c in a.reshape(-1, 3)[::7]}
    assert len(colours) > 20, 'the canvas looks blank'

    def has(rgb: tuple[int, int, int], tol: int = 12) -> bool:
        return bool(np.any(np.all(np.abs(a.astype(int) - rgb) <= tol, axis=-1)))

    assert has((51, 102, 255)), 'no UAV drawn'
    assert has((26, 204, 51)), 'no satisfied (green) device drawn'
    assert has((255, 0, 0), tol=40) or has((255, 229, 0), tol=40), 'no unsatisfied device'
    assert np.count_nonzero(np.any(a != b, axis=-1)) > 100, 'the UAVs did not move'


def test_a_late_client_gets_the_device_map_then_the_latest_slot(view, params):
    """Nothing is logged before a client subscribes: ``refresh`` (the viz node calls it while
    the world is idle) gives it the map alone before the first slot (slot -1, no UAVs), then the
    latest slot, its UAVs named as the plots name them."""
    from uav_wet.viz.plots import uav_label
    client = Client(view.port)
    client.wait_for(lv.STATE_TOPIC, lv.SCENE_TOPIC)
    client.subscribe((1, lv.STATE_TOPIC), (2, lv.SCENE_TOPIC))
    assert not view.refresh()  # nothing to show yet: no map, no slot
    view.devices(device_map(params), run=2, episode=5)
    got = client.collect(view.refresh, {1, 2})
    state = json.loads(got[1][1])
    assert (state['run'], state['episode'], state['slot']) == (2, 5, -1)
    assert state['uavs'] == [] and state['trails'] == []
    np.testing.assert_allclose(state['devices'], device_map(params))
    assert len(got[2][1]) > 50  # the scene: ground and device cylinders
    st = slot_state(params)
    view.slot(**st)
    later = Client(view.port)  # a second page, opened after the slot was logged
    later.wait_for(lv.STATE_TOPIC)
    later.subscribe((1, lv.STATE_TOPIC))
    state = json.loads(later.collect(view.refresh, {1})[1][1])
    assert (state['episode'], state['slot']) == (5, 3)
    assert [u['label'] for u in state['uavs']] == [uav_label(k) for k in
                                                   range(params.scenario.n_uavs)]
    assert state['uavs'][0]['label'] == 'UAV-1 (/uav0)'
    view.devices(device_map(params), run=2, episode=6)  # a new episode's map: the map alone
    state = json.loads(later.collect(view.refresh, {1})[1][1])
    assert (state['episode'], state['slot'], state['uavs']) == (6, -1, [])
    client.ws.close()
    later.ws.close()


def test_the_labels_name_the_worlds_namespace(params):
    view = lv.LiveView(params, port=0, http_port=0, namespace='/sim0')
    assert view.labels[:2] == ['UAV-1 (/sim0/uav0)', 'UAV-2 (/sim0/uav1)']
    assert lv.LiveView(params, namespace='/').labels[0] == 'UAV-1 (/uav0)'


@pytest.mark.skipif(not CHROMIUM.exists(), reason=f'no browser at {CHROMIUM}')
def test_the_page_draws_the_devices_before_the_first_slot(view, params):
    """A page opened before any slot (the world held at slot 0): the area and the devices are
    drawn, the status is live; then a slot's UAVs carry the plots' labels."""
    from uav_wet.viz.plots import uav_label
    view.devices(device_map(params), run=2, episode=5)
    stop = threading.Event()

    def idle() -> None:  # what the viz node does while no slot comes
        while not stop.is_set():
            view.refresh()
            stop.wait(0.25)

    refresher = threading.Thread(target=idle, daemon=True)
    refresher.start()
    try:
        with browser_page() as page:
            shown = open_and_time(page, view.url)
            shot = png(page.locator('canvas').screenshot())
            last = page.evaluate('window.uavWetView.last')
            status = page.locator('#status').text_content()
            info = page.locator('#info').text_content()
            view.slot(**slot_state(params))
            page.wait_for_function('window.uavWetView.last.slot === 3', timeout=2000)
            labels = page.evaluate('window.uavWetView.labels')
    finally:
        stop.set()
        refresher.join()
    assert shown < 2.0 and status == 'live', (shown, status)
    assert last['slot'] == -1 and len(last['devices']) == params.scenario.n_devices
    assert 'waiting for slot 0' in info, info
    yellow = np.all(np.abs(shot.astype(int) - (255, 230, 0)) <= 12, axis=-1)
    assert np.count_nonzero(yellow) > 20 * params.scenario.n_devices, 'no device drawn'
    assert not np.any(np.all(np.abs(shot.astype(int) - (51, 102, 255)) <= 12, axis=-1))
    assert labels == [uav_label(k) for k in range(params.scenario.n_uavs)]
