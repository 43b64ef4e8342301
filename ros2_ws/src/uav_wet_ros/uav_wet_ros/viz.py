"""``viz``: the live view of one world, for Foxglove and for any browser.

Started in the world's namespace (root for ``uav-wet up --view``, ``/sim0`` for ``up --train
--view``, ``view:=true`` in the launch files) with the world's parameter file. It reads three
topics that the world publishes every slot anyway, ``global/observation`` (every UAV's local
state: positions, batteries, HoE), ``global/action`` (the applied actions: heading, WET) and the
latched ``iot/positions``, and hands each slot to :class:`~uav_wet_ros.view.live_view.LiveView`: a
Foxglove WebSocket on ``host:port`` (default 127.0.0.1:8765) with the 3-D scene ``/view/scene``,
the page's state ``/view/state`` and these raw topics as DDS carried them, and the browser page
on ``host:page_port`` (default 8766).

It never slows the world: it is its own process, its per-slot readers are best-effort with a
queue of one (a slow view drops frames; a best-effort reader never holds a reliable writer
back), and the WebSocket server queues and drops per client.

A page opened while the world is idle (held at slot 0 waiting for its agents, or paused) still
draws: the latest observation is kept even while nobody watches (its bytes; decoded only when
shown), and every ``IDLE_S`` s without a new frame the latest state is shown again (a client
gets no message logged before it subscribed) or, before any observation, the area and the
devices of the latched ``iot/positions``.
"""
from __future__ import annotations

from functools import partial
import math
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from uav_wet.errors import UserError
from uav_wet.sim.model import ObsLayout
from uav_wet_ros import node
from uav_wet_ros import parameters as prm
from uav_wet_ros.view.live_view import LiveView
from uav_wet_ros.wire import arrays
from uav_wet_ros.wire import topics as itf
from uav_wet_ros.wire.decode import decode_bounded, tagged_bound
from uav_wet_ros.wire.topics import VIEW

ARRAY = 'std_msgs/msg/Float64MultiArray'
IDLE_S = 0.5  # s without a new frame after which a watched view is shown its latest state again


def latest_only() -> QoSProfile:
    """Best effort, volatile, a queue of one: the newest slot, never back-pressure."""
    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


class Viz(Node):
    EVENTS_EXECUTOR = True  # rclpy's C++ executor: about half the CPU per callback of Python's

    def __init__(self) -> None:
        super().__init__(VIEW, **prm.NODE_OPTIONS)
        self.params = prm.declare_model_params(self)
        d = partial(prm.declare, self)
        host = d('host', '127.0.0.1', 'address the servers listen on (loopback by default)')
        port = d('port', 8765, 'Foxglove WebSocket port (0: any free port)', bounds=(0, 65535))
        page_port = d('page_port', 8766, 'browser page port (0: any free port)',
                      bounds=(0, 65535))
        max_fps = d('max_fps', 30.0, 'slots shown per second at most (a faster world is shown '
                    'every few slots)', bounds=(0.1, 1000.0))
        self.min_period = 1.0 / float(max_fps)
        self.shown = -math.inf  # when the last slot was shown (monotonic s)
        s = self.params.scenario
        self.u, self.i = s.n_uavs, s.n_devices
        self.layout = ObsLayout(self.i)
        self.view = LiveView(self.params, host=host, port=port, http_port=page_port,
                             namespace=self.get_namespace())
        try:
            self.view.start()
        except (OSError, RuntimeError) as exc:  # foxglove-sdk reports a busy port as RuntimeError
            self.view.stop()
            raise UserError(f'viz: cannot listen on {host}:{port} (WebSocket) / {page_port} '
                            f'(page): {str(exc).splitlines()[0]}') from None
        self.heading = np.zeros(self.u)
        self.wet = np.zeros(self.u, dtype=bool)
        self.key: tuple[int, int] | None = None  # (run, episode) of the last slot shown
        self.last_action: tuple[tuple[int, int, int], np.ndarray] | None = None
        self.action_bytes: bytes | None = None
        self.obs_bytes: bytes | None = None  # the latest observation not shown yet
        self.bad = 0
        self.create_subscription(Float64MultiArray, itf.DEVICE_POSITIONS, self._on_positions,
                                 itf.qos_latched(), raw=True)
        self.create_subscription(Float64MultiArray, itf.GLOBAL_ACTION, self._on_action,
                                 latest_only(), raw=True)
        self.create_subscription(Float64MultiArray, itf.GLOBAL_OBSERVATION, self._on_obs,
                                 latest_only(), raw=True)
        # full names of the raw channels, resolved once (the viz node's namespace is the world's)
        self.obs_topic = self.resolve_topic_name(itf.GLOBAL_OBSERVATION)
        self.positions_topic = self.resolve_topic_name(itf.DEVICE_POSITIONS)
        self.view.channel(self.obs_topic, ARRAY)  # advertised from the start
        self.create_timer(IDLE_S / 2, self._on_idle, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'live view: open {self.view.url} in a browser, or connect '
                               f'Foxglove to ws://{host}:{self.view.port}')

    def _decode(self, data: bytes, size: int, topic: str):
        """``(tag, payload)`` of a tagged array of ``size`` numbers, or None (counted, logged
        throttled): bytes over its size bound are not deserialized (origin.decode_bounded)."""
        msg, why = decode_bounded(data, Float64MultiArray, tagged_bound(size))
        try:
            got = None if msg is None else arrays.untag(msg, size)
        except Exception:  # noqa: BLE001 - a Float64MultiArray of another layout
            got = None
        if got is None:
            self.bad += 1
            self.get_logger().warning(f'{why or "malformed"} {topic} ignored ({self.bad} so far)',
                                      throttle_duration_sec=5.0)
        return got

    def _on_positions(self, data: bytes) -> None:
        got = self._decode(data, 2 * self.i, itf.DEVICE_POSITIONS)
        if got is not None and np.isfinite(got[1]).all():
            self.view.raw(self.positions_topic, ARRAY, data, 0)  # only what was checked
            (run, episode, _), xy = got
            self.view.devices(xy.reshape(self.i, 2), run, episode)

    def _on_action(self, data: bytes) -> None:
        self.action_bytes = data  # decoded only for a slot that is shown

    def _on_obs(self, data: bytes) -> None:
        # Nobody watching, or a frame shown less than 1/max_fps s ago: nothing to build (the
        # world may run hundreds of slots per second; a display needs a few dozen).
        self.obs_bytes = data
        now = time.monotonic()
        if now - self.shown < self.min_period or not self.view.watched():
            return
        self._show(now)

    def _on_idle(self) -> None:
        """No new frame for IDLE_S s: the observation not shown yet, else the latest state
        again (or the device map alone), for a client that came since."""
        now = time.monotonic()
        if now - self.shown < IDLE_S or not self.view.watched():
            return
        if self.obs_bytes is not None:
            self._show(now)
        else:
            self.view.refresh()
            self.shown = now

    def _show(self, now: float) -> None:
        data, self.obs_bytes = self.obs_bytes, None
        self.shown = now
        if self.action_bytes is not None:
            got = self._decode(self.action_bytes, 4 * self.u, itf.GLOBAL_ACTION)
            self.action_bytes = None
            if got is not None:
                self.last_action = (got[0], got[1].reshape(self.u, 4))
        got = self._decode(data, self.u * self.layout.dim, itf.GLOBAL_OBSERVATION)
        if got is None:
            return
        (run, episode, slot), values = got
        obs = values.reshape(self.u, self.layout.dim)
        if not np.isfinite(obs).all():
            self.bad += 1
            return
        self.view.raw(self.obs_topic, ARRAY, data, 0)  # only what was checked
        if self.key != (run, episode):  # a new episode: no move, no WET yet
            self.key = (run, episode)
            self.heading[:] = 0.0
        self.wet[:] = False
        if self.last_action is not None and self.last_action[0] == (run, episode, slot - 1):
            a = self.last_action[1]
            moved = a[:, 0] > 0
            self.heading = np.where(moved, a[:, 1], self.heading)
            self.wet = a[:, 2] >= 0  # C_u = 1 iff c >= 0 (docs/model.md)
        lay = self.layout
        self.view.slot(run, episode, slot, obs[:, lay.xy], self.heading, self.wet,
                       obs[:, lay.uav_battery], obs[0, lay.hoe], obs[0, lay.device_battery])

    def close(self) -> None:
        self.view.stop()


def main(args: list[str] | None = None) -> int:
    return node.run_node(VIEW, Viz, args)


if __name__ == '__main__':
    raise SystemExit(main())
