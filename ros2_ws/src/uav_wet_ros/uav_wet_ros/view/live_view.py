"""A live view of the world without DDS: a Foxglove WebSocket server and a small HTTP server.

:class:`LiveView` is fed one slot at a time (``slot``) and serves

* ``/view/state`` (JSON, with a JSON schema): everything the browser page needs to draw the slot,
  each UAV named as every display of the project names it (``UAV-1 (/uav0)``,
  :func:`uav_wet.viz.plots.uav_label`); before the first slot of a device map, the area and the
  devices alone (``slot`` -1, no UAVs);
* ``/view/scene`` (``foxglove.SceneUpdate``, frame ``world``, metres): the ground, one cylinder per
  device (coloured by HoE as :mod:`uav_wet.viz.palette` says, height proportional to its battery),
  the UAVs as arrows along their heading at the flight altitude, the WET discs and the trails,
  for Foxglove's 3D panel;
* any ROS 2 message forwarded as its CDR bytes (``raw``: encoding ``cdr``, schema ``ros2msg``);
* over HTTP: the page ``web/view.html`` at ``/`` (the WebSocket port substituted) and the
  Foxglove layout ``web/foxglove_layout.json`` at ``/layout.json``.

Nothing here waits for a client: the SDK's ``log`` only queues (a slow client loses its oldest
messages, the SDK's backlog), and a channel nobody subscribes to is not built. A client gets no
message logged before it subscribed: ``refresh`` logs the latest state again (the owner calls it
while the world is idle, e.g. held at slot 0 waiting for agents). Each LiveView logs
into its own ``foxglove.Context``, so two in one process do not share channels. No rclpy here.
"""
from __future__ import annotations

from collections import deque
from functools import lru_cache
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
import math
from pathlib import Path
import threading
from urllib.parse import urlsplit

import foxglove
from foxglove.channels import SceneUpdateChannel
import foxglove.messages as fm
import numpy as np

from uav_wet.params import Params
from uav_wet.sim.physics import charging_radius
from uav_wet.viz.palette import DISC, HOE_RED, hoe_rgba, SATISFIED, UAV  # noqa: F401 (re-exported)
from uav_wet.viz.plots import uav_label

WEB = Path(__file__).with_name('web')
PAGE, LAYOUT = WEB / 'view.html', WEB / 'foxglove_layout.json'
WS_PORT_PLACEHOLDER = '__WS_PORT__'
STATE_TOPIC, SCENE_TOPIC = '/view/state', '/view/scene'
FRAME = 'world'
GROUND = (0.5, 0.5, 0.5, 0.25)
TRAIL = (0.2, 0.4, 1.0, 0.6)

_NUMBERS = {'type': 'array', 'items': {'type': 'number'}}
STATE_SCHEMA = {
    'title': 'uav_wet.LiveState', 'type': 'object',
    'properties': {
        **{k: {'type': 'integer'} for k in ('run', 'episode', 'slot', 'n_slots', 'satisfied')},
        **{k: {'type': 'number'} for k in (
            'altitude', 'charging_radius', 'uav_battery_max', 'uav_battery_min',
            'device_threshold', 'device_battery_max', 'hoe_mean', 'hoe_max')},
        'area': _NUMBERS, 'hoe': _NUMBERS, 'device_battery': _NUMBERS,
        'devices': {'type': 'array', 'items': _NUMBERS},
        'uavs': {'type': 'array', 'items': {'type': 'object', 'properties': {
            'x': {'type': 'number'}, 'y': {'type': 'number'}, 'heading': {'type': 'number'},
            'wet': {'type': 'boolean'}, 'battery': {'type': 'number'},
            'label': {'type': 'string'}}}},
        'trails': {'type': 'array', 'items': {'type': 'array', 'items': _NUMBERS}},
    },
}


def _color(rgba: tuple[float, float, float, float]) -> fm.Color:
    return fm.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=x, y=y, z=z),
                   orientation=fm.Quaternion(z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw)))


@lru_cache(maxsize=1)
def _typestore():
    """The ROS 2 message definitions of rosbags (loaded once: a few tenths of a second)."""
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_KILTED)


def ros2msg_schema(msgtype: str) -> foxglove.Schema:
    """The MCAP ``ros2msg`` schema of ``msgtype`` (e.g. ``std_msgs/msg/Float64MultiArray``): its
    .msg text followed by the definitions it depends on, as rosbags generates it."""
    text, _ = _typestore().generate_msgdef(msgtype, ros_version=2)
    return foxglove.Schema(name=msgtype, encoding='ros2msg', data=text.encode())


def _wait_until_free(host: str, port: int, timeout_s: float = 3.0) -> bool:
    """Whether ``port`` can be bound again (as a server binds it, SO_REUSEADDR) within
    ``timeout_s``: the WebSocket server closes its listening socket after ``stop`` returns, so
    that a view restarted at once on the same port found it still in use (seen 1 in ~5 runs)."""
    import socket
    import time

    end = time.monotonic() + timeout_s
    while True:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind((host, port))
                return True
            except OSError:
                if time.monotonic() > end:
                    return False
        time.sleep(0.02)


class LiveView:
    """The live view of one world: ``start``, then ``devices`` per episode, ``slot`` per slot and
    ``raw`` per forwarded ROS message (all from one thread), ``stop`` at the end. ``port`` and
    ``http_port`` 0 pick free ports; after ``start`` they hold the ports bound. ``trail``: how
    many positions per UAV the trails keep (cleared when the run or the episode changes).
    ``namespace``: the world's ('' or e.g. /sim0), in the UAVs' labels."""

    def __init__(self, params: Params, host: str = '127.0.0.1', port: int = 8765,
                 http_port: int = 8766, trail: int = 50, namespace: str = ''):
        self.params = params
        self.labels = [uav_label(k, namespace) for k in range(params.scenario.n_uavs)]
        self.host, self.port, self.http_port = host, port, http_port
        self.context = foxglove.Context()
        self._state = foxglove.Channel(STATE_TOPIC, schema=STATE_SCHEMA, context=self.context)
        self._scene = SceneUpdateChannel(SCENE_TOPIC, context=self.context)
        self._raw: dict[str, foxglove.Channel] = {}
        self._server = None
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None
        self._device_xy: np.ndarray | None = None
        self._map_key: tuple[int, int] | None = None  # (run, episode) of the device map
        self._latest: tuple | None = None  # the arguments of the latest ``slot``
        self._trails = [deque(maxlen=trail) for _ in range(params.scenario.n_uavs)]
        self._episode: tuple[int, int] | None = None
        self.radius = charging_radius(params)

    @property
    def url(self) -> str:
        """The page's address (``host`` 0.0.0.0 or '' is shown as 127.0.0.1)."""
        host = '127.0.0.1' if self.host in ('', '0.0.0.0') else self.host
        return f'http://{host}:{self.http_port}/'

    def start(self) -> None:
        """Start the Foxglove WebSocket server, then the HTTP server in a daemon thread."""
        if self._server is not None:
            return
        self._server = foxglove.start_server(name='uav-wet', host=self.host, port=self.port,
                                             context=self.context)
        try:
            page = PAGE.read_text().replace(WS_PORT_PLACEHOLDER, str(self._server.port)).encode()
            files = {'/': ('text/html; charset=utf-8', page),
                     '/index.html': ('text/html; charset=utf-8', page),
                     '/layout.json': ('application/json', LAYOUT.read_bytes())}
            self._httpd = ThreadingHTTPServer((self.host, self.http_port), _handler(files))
        except BaseException:
            self._server.stop()
            self._server = None
            raise
        self.port, self.http_port = self._server.port, self._httpd.server_address[1]
        self._thread = threading.Thread(target=self._httpd.serve_forever, args=(0.1,),
                                        name='live-view-http', daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop both servers and free their ports; a second call does nothing."""
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
            self._thread.join()
            self._httpd = self._thread = None
        if self._server is not None:
            self._server.stop()
            self._server = None
            _wait_until_free(self.host, self.port)  # the server lets its socket go in the back


    def __enter__(self) -> LiveView:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def devices(self, device_xy, run: int | None = None, episode: int | None = None) -> None:
        """The device map (I, 2) m of the current episode (``run``, ``episode``, if known)."""
        self._device_xy = np.asarray(device_xy, dtype=float).reshape(-1, 2)
        self._map_key = None if run is None or episode is None else (int(run), int(episode))

    def refresh(self) -> bool:
        """Log the latest state again, for a client that subscribed since it was logged: the
        latest slot's, or, before the first slot of the current device map, the area and the
        devices alone. Returns whether something was logged."""
        if not (self._state.has_sinks() or self._scene.has_sinks()):
            return False
        latest = self._latest
        if latest is not None and self._map_key not in (None, tuple(latest[:2])):
            latest = None  # a slot of the episode before the map
        if latest is not None:
            state = self._state_dict(*latest)
        elif self._device_xy is not None:
            run, episode = self._map_key or (0, 0)
            state = self._state_dict(run, episode, -1, np.empty((0, 2)), [], [], [], [], [],
                                     trails=False)
        else:
            return False
        self._log(state)
        return True

    def slot(self, run: int, episode: int, slot: int, uav_xy, heading, wet, uav_battery, hoe,
             device_battery) -> None:
        """One slot's state: ``uav_xy`` (U, 2) m, ``heading`` (U,) rad, ``wet`` (U,) (WET on in
        the slot), ``uav_battery`` (U,) W*s, ``hoe`` (I,), ``device_battery`` (I,) mW*s."""
        uav_xy = np.asarray(uav_xy, dtype=float).reshape(-1, 2)
        if self._episode != (run, episode):
            self._episode = (run, episode)
            for t in self._trails:
                t.clear()
        for t, (x, y) in zip(self._trails, uav_xy.tolist()):
            t.append((x, y))
        self._latest = (run, episode, slot, *(np.array(a) for a in (  # copies: kept for refresh
            uav_xy, heading, wet, uav_battery, hoe, device_battery)))
        if not (self._state.has_sinks() or self._scene.has_sinks()):
            return
        self._log(self._state_dict(*self._latest))

    def _log(self, state: dict) -> None:
        if self._state.has_sinks():
            self._state.log(state)
        if self._scene.has_sinks():
            self._scene.log(self._scene_update(state))

    def watched(self) -> bool:
        """Some client subscribes to one of the channels (else a slot need not be built)."""
        return (self._state.has_sinks() or self._scene.has_sinks()
                or any(c.has_sinks() for c in self._raw.values()))

    def raw(self, topic: str, msgtype: str, data: bytes, log_time_ns: int) -> None:
        """Forward a ROS 2 message as DDS carries it (CDR ``data``) on ``topic``; the channel
        (one per topic, typed by the first ``msgtype`` seen) is created on first use."""
        self.channel(topic, msgtype).log(bytes(data), log_time=int(log_time_ns))

    def channel(self, topic: str, msgtype: str):
        """The raw channel of ``topic`` (created, and so advertised, on the first call)."""
        channel = self._raw.get(topic)
        if channel is None:
            channel = foxglove.Channel(topic, message_encoding='cdr',
                                       schema=ros2msg_schema(msgtype), context=self.context)
            self._raw[topic] = channel
        return channel

    def _state_dict(self, run, episode, slot, uav_xy, heading, wet, uav_battery, hoe,
                    device_battery, trails: bool = True) -> dict:
        s, e = self.params.scenario, self.params.energy
        hoe = np.asarray(hoe, dtype=float).ravel()
        battery = np.asarray(device_battery, dtype=float).ravel()
        devices = [] if self._device_xy is None else self._device_xy.tolist()
        uavs = [{'x': x, 'y': y, 'heading': float(h), 'wet': bool(w), 'battery': float(b),
                 'label': name}
                for (x, y), h, w, b, name in zip(uav_xy.tolist(), np.ravel(heading),
                                                 np.ravel(wet), np.ravel(uav_battery),
                                                 self.labels)]
        return {
            'run': int(run), 'episode': int(episode), 'slot': int(slot), 'n_slots': s.n_slots,
            'area': [float(a) for a in s.area], 'altitude': float(s.altitude),
            'charging_radius': float(self.radius),
            'uav_battery_max': e.uav_battery_max, 'uav_battery_min': e.uav_battery_min,
            'device_threshold': e.device_threshold, 'device_battery_max': e.device_battery_max,
            'devices': devices, 'hoe': hoe.tolist(), 'device_battery': battery.tolist(),
            'satisfied': int(np.sum(battery >= e.device_threshold)),
            'hoe_mean': float(hoe.mean()) if hoe.size else 0.0,
            'hoe_max': float(hoe.max()) if hoe.size else 0.0,
            'uavs': uavs,
            'trails': [[list(p) for p in t] for t in self._trails] if trails else [],
        }

    def _scene_update(self, st: dict) -> fm.SceneUpdate:
        """The 3D scene of a slot; every entity is sent whole, replacing the one of the slot
        before (an empty ``charging`` entity clears the discs)."""
        W, L = st['area']
        alt, size = st['altitude'], max(W, L) / 100.0  # a device's/arrow's scale in metres

        def entity(name: str, **primitives) -> fm.SceneEntity:
            return fm.SceneEntity(frame_id=FRAME, id=name, **primitives)

        cylinders = []
        n = len(st['devices'])  # before the first slot: the map alone, no HoE or batteries yet
        hoe, battery = (st[k] if len(st[k]) == n else [0.0] * n for k in ('hoe', 'device_battery'))
        for (x, y), h, b in zip(st['devices'], hoe, battery):
            z = max(alt * b / st['device_battery_max'], 0.1)  # full battery: the UAVs' altitude
            cylinders.append(fm.CylinderPrimitive(
                pose=_pose(x, y, 0.5 * z), size=fm.Vector3(x=size, y=size, z=z),
                bottom_scale=1.0, top_scale=1.0,
                color=_color(hoe_rgba(h, b, st['device_threshold']))))
        arrows, discs = [], []
        for u in st['uavs']:
            arrows.append(fm.ArrowPrimitive(
                pose=_pose(u['x'], u['y'], alt, u['heading']), shaft_length=2.0 * size,
                shaft_diameter=0.4 * size, head_length=size, head_diameter=size,
                color=_color(UAV)))
            if u['wet'] and st['charging_radius'] > 0:
                d = 2.0 * st['charging_radius']
                discs.append(fm.CylinderPrimitive(
                    pose=_pose(u['x'], u['y'], 0.05), size=fm.Vector3(x=d, y=d, z=0.1),
                    bottom_scale=1.0, top_scale=1.0, color=_color(DISC)))
        lines = [fm.LinePrimitive(pose=_pose(0.0, 0.0, alt), thickness=2.0,
                                  scale_invariant=True, color=_color(TRAIL),
                                  points=[fm.Point3(x=x, y=y) for x, y in t])
                 for t in st['trails'] if len(t) > 1]
        ground = fm.CubePrimitive(pose=_pose(0.5 * W, 0.5 * L, -0.05),
                                  size=fm.Vector3(x=W, y=L, z=0.1), color=_color(GROUND))
        return fm.SceneUpdate(entities=[
            entity('ground', cubes=[ground]), entity('devices', cylinders=cylinders),
            entity('uavs', arrows=arrows), entity('charging', cylinders=discs),
            entity('trails', lines=lines)])


def _handler(files: dict[str, tuple[str, bytes]]) -> type[BaseHTTPRequestHandler]:
    """A request handler serving ``files`` (path -> (content type, body)), 404 otherwise."""

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # noqa: N802 (http.server's name)
            found = files.get(urlsplit(self.path).path)
            if found is None:
                self.send_error(404)
                return
            kind, body = found
            self.send_response(200)
            self.send_header('Content-Type', kind)
            self.send_header('Content-Length', str(len(body)))
            self.send_header('Cache-Control', 'no-store')
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, format: str, *args) -> None:
            pass  # quiet: the world's log is for the world

    return Handler
