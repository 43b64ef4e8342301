"""Every node's heartbeat and health on ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``).

Each uav-wet node publishes one :class:`DiagnosticStatus` a second from a timer of its own
executor (so the beat stops when the executor stops making progress, not only when the process
dies): its fully qualified node name, a level (OK, WARN, ERROR), a one-line message, the host
as ``hardware_id``, and key-values: the node's own figures (the world's slot rate and last
slot, an agent's decisions and decision time, the controller's experience written, its lag and
the learner's updates/s) and the ones every node has: ``pid``, ``beat`` (a counter) and
``timer_lag_ms``, how late this beat's timer ran (a starved executor: WARN past
:data:`LAG_WARN_S`). ``ros2 topic echo /diagnostics`` shows them; the ``system_manager`` node
reads them as heartbeats and publishes STALE or ERROR for a node that fell silent.
"""
from __future__ import annotations

from collections.abc import Callable
import math
import os
import socket
import time
from typing import Any

from uav_wet_ros.wire.topics import DIAGNOSTICS as TOPIC

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}
PERIOD_S = 1.0
LAG_WARN_S = 0.5  # a beat this late: the executor is starved (WARN)

Report = Callable[[], tuple[int, str, dict[str, Any]]]


def text(value: Any) -> str:
    """A key-value's value as diagnostics carry it (a string): floats to 4 significant
    digits, ``None`` as ``''``."""
    if value is None:
        return ''
    if isinstance(value, float):
        return f'{value:.4g}' if math.isfinite(value) else str(value)
    return str(value)


class Rate:
    """Events per second between two readings of a counter (``per_s(count, now)``)."""

    def __init__(self):
        self.count: int | None = None
        self.at = 0.0

    def per_s(self, count: int, now: float) -> float | None:
        prev, at = self.count, self.at
        self.count, self.at = int(count), now
        if prev is None or now <= at:
            return None
        return (int(count) - prev) / (now - at)


class Health:
    """``node``'s heartbeat: ``report()`` gives (level, message, key-values) once per
    ``period_s`` of steady (wall) time, also under ``use_sim_time``. The beat comes from a timer
    of the node's executor, and from the node's own work (:meth:`maybe_beat`, called per slot or
    decision): a node whose timers run late behind its work (a controller whose learner holds
    the interpreter) still beats while its executor makes progress, and says how late its timer
    is (``timer_lag_ms``, WARN past :data:`LAG_WARN_S`). An exception in ``report`` is an ERROR
    beat naming it, never an exception out of the node."""

    def __init__(self, node, report: Report, period_s: float = PERIOD_S):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock, ClockType

        self.node, self.report, self.period_s = node, report, float(period_s)
        self.name = node.get_fully_qualified_name()
        self.host = socket.gethostname()
        self.pid = os.getpid()
        self.beats = 0
        self.last = self.last_tick = time.monotonic()
        self.ticks = 0
        self.lag_s = self.max_lag_s = 0.0
        self.pub = node.create_publisher(DiagnosticArray, TOPIC, 10)
        self.timer = node.create_timer(self.period_s, self._on_timer,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.beat()  # at once: a restarted node is seen a period sooner

    def _on_timer(self) -> None:
        now = time.monotonic()
        self.lag_s = max(0.0, now - self.last_tick - self.period_s) if self.ticks else 0.0
        self.last_tick, self.ticks = now, self.ticks + 1
        if now - self.last >= 0.5 * self.period_s:
            self.beat()

    def maybe_beat(self) -> None:
        """A beat if a period has passed since the last: cheap, for a node's hot path."""
        if time.monotonic() - self.last >= self.period_s:
            self.beat()

    def beat(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        now = time.monotonic()
        self.last = now
        # how late the timer is now, or was at its last tick
        lag = max(self.lag_s, now - self.last_tick - self.period_s) if self.ticks else 0.0
        self.max_lag_s = max(self.max_lag_s, lag)
        try:
            level, message, values = self.report()
        except Exception as exc:  # noqa: BLE001 (a report must not stop the heartbeat)
            level, message, values = ERROR, f'health report failed: {type(exc).__name__}: ' \
                                            f'{exc}', {}
        if lag > LAG_WARN_S and level < WARN:
            level, message = WARN, f'timer {lag:.1f} s late (executor starved); {message}'
        self.beats += 1
        values = {'pid': self.pid, 'beat': self.beats, 'timer_lag_ms': 1e3 * lag,
                  'max_timer_lag_ms': 1e3 * self.max_lag_s, **values}
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = [status(level, self.name, message, self.host, values)]
        self.pub.publish(msg)

    def farewell(self, why: str) -> None:
        """The last beat, as the node stops (``state`` ``finalized``): the manager stops
        watching it rather than take its silence for a loss."""
        from diagnostic_msgs.msg import DiagnosticArray

        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = [status(OK, self.name, f'stopping ({why})', self.host,
                             {'pid': self.pid, 'beat': self.beats + 1, 'state': FINALIZED})]
        try:
            self.pub.publish(msg)
        except Exception:  # noqa: BLE001 (best effort: the context may be going)
            pass


FINALIZED = 'finalized'  # the state of a node's farewell beat
TRAINING_DONE = 'training done'  # the training controller's farewell once its run has ended


def status(level: int, name: str, message: str, host: str, values: dict[str, Any]):
    """One ``diagnostic_msgs/DiagnosticStatus``."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    return DiagnosticStatus(level=bytes([level]), name=name, message=message,
                            hardware_id=host,
                            values=[KeyValue(key=k, value=text(v)) for k, v in values.items()])


def level_of(st) -> int | None:
    """The level of a received status as an int (``None`` if it is none of the four)."""
    raw = st.level
    value = raw[0] if isinstance(raw, (bytes, bytearray)) and len(raw) == 1 else raw
    return value if isinstance(value, int) and value in LEVEL_NAMES else None
