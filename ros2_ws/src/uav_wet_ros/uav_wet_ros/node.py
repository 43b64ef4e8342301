"""What every node of this package shares around its ``Node`` class: ``main()``'s wrapper
(:func:`run_node`: DDS settings, the stop signals, one-line errors, clean-up), and the small
tools of its statistics and logs (:class:`Durations`, :class:`Throttle`, :class:`Deliveries`).
The nodes' parameters: :mod:`uav_wet_ros.parameters`; the topics: :mod:`uav_wet_ros.wire`."""
from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
import os
from pathlib import Path
import sys
import time
from typing import Any

import numpy as np

from uav_wet.errors import UserError


class Deliveries:
    """The samples a node has already taken from a topic it reads through several readers
    (e.g. one latched and one volatile): ``first(info)`` is true for a sample's first delivery,
    from the message info of rclpy's two-argument subscription callbacks. A sample is its
    source timestamp and publication sequence number, with the publisher gid where rclpy gives
    it (rclpy 9, Kilted; rclpy 7, Jazzy, does not: the timestamp and sequence number of one
    write are the same in every reader's copy either way). A middleware that gives no
    sequence number makes every delivery first."""

    def __init__(self, keep: int = 64):
        self.seen: deque[tuple[bytes, int, int]] = deque(maxlen=keep)

    def first(self, info: dict | None) -> bool:
        try:
            gid = info.get('publisher_gid') or {}
            key = (bytes(gid.get('data', b'')), int(info['source_timestamp']),
                   int(info['publication_sequence_number']))
        except (AttributeError, KeyError, TypeError, ValueError):
            return True
        if key in self.seen:
            return False
        self.seen.append(key)
        return True


class Throttle:
    """At most one message per key every ``period_s`` (rclpy's ``throttle_duration_sec`` is per
    call site; this is per key, e.g. (fault, UAV)). ``allow`` returns ``None`` to stay quiet,
    else the number of messages held back since the last one."""

    def __init__(self, period_s: float):
        self.period_s = float(period_s)
        self.last: dict[Any, float] = {}
        self.held: dict[Any, int] = {}

    def allow(self, key: Any, now: float) -> int | None:
        last = self.last.get(key)
        if last is not None and now - last < self.period_s:
            self.held[key] = self.held.get(key, 0) + 1
            return None
        self.last[key] = now
        return self.held.pop(key, 0)


# -- main ----------------------------------------------------------------------------------------
STOP_SIGNALS = ('SIGINT', 'SIGTERM')


def run_node(prog: str, make_node: Callable[[], Any], args: list[str] | None = None) -> int:
    """``main()`` of every node: init rclpy, build the node, spin until SIGINT/SIGTERM (or until
    the node's ``finished`` future, if it has one, completes with the exit status), then clean
    up: the node's ``close()`` (the controller's last checkpoint), ``destroy_node``, shutdown.

    The stop signals are this function's, not rclpy's (``SignalHandlerOptions.NO``): rclpy's
    handler shuts the context down under a running callback (``context is invalid``) and a
    second SIGINT (a terminal's Ctrl-C reaches a ``ros2 launch`` child twice: from the terminal
    and from launch) raised ``KeyboardInterrupt`` in the middle of the clean-up. Here the first
    signal asks the spin loop to stop after the callback in progress; later ones during the
    clean-up (and after it, until the process exits) are counted and ignored, so ``close()``
    always completes; a stop by signal exits 0 without a traceback. Bad parameters or files end
    the process with one line on stderr and exit status 2. Fast DDS reads
    :data:`FASTDDS_PROFILES` unless ``FASTDDS_DEFAULT_PROFILES_FILE`` names another profile
    file."""
    import signal

    # Before rclpy creates the DDS participant: loopback-only sockets where discovery is to stay
    # on this host, and faster discovery of nodes that join late.
    from uav_wet_ros.wire.dds import dds_environment
    os.environ.update(dds_environment(dict(os.environ)))
    import rclpy
    from rclpy.exceptions import InvalidParameterTypeException, ParameterException
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.task import Future


    stops: list[str] = []

    def on_stop(signum, frame) -> None:
        stops.append(signal.Signals(signum).name)

    previous = {name: signal.signal(getattr(signal, name), on_stop) for name in STOP_SIGNALS}
    try:
        try:
            rclpy.init(args=sys.argv if args is None else args,
                       signal_handler_options=SignalHandlerOptions.NO)
        except Exception as exc:  # rcl reports a bad --params-file or --ros-args as RCLError
            print(f'{prog}: error: {_first_line(exc)}', file=sys.stderr)
            return 2
        node = None
        executor = None
        code = 0
        try:
            node = make_node()
            if not any(str(s.srv_name).endswith('/set_parameters') for s in node.services):
                serve_parameters(node)  # the guarded ones (nodes built with NODE_OPTIONS)
            executor = _executor(node, SingleThreadedExecutor)
            executor.add_node(node)
            finished = getattr(node, 'finished', None)
            # A Python signal handler runs between callbacks: wake up at least every 0.1 s. The
            # events executor runs for up to 0.1 s per call (its spin_once takes one callback,
            # and the loop around it cost more than the callbacks).
            events = not isinstance(executor, SingleThreadedExecutor)
            until = finished if finished is not None else Future()
            while not stops and rclpy.ok() and not until.done():
                if events:
                    executor.spin_until_future_complete(until, timeout_sec=0.1)
                else:
                    executor.spin_once(timeout_sec=0.1)
            if finished is not None and finished.done():
                code = finished.result()
        except (UserError, ParameterException, InvalidParameterTypeException) as exc:
            print(f'{prog}: error: {_first_line(exc)}', file=sys.stderr)
            code = 2
        except (KeyboardInterrupt, ExternalShutdownException):
            code = 0
        finally:
            if stops and node is not None:
                node.get_logger().info(f'{stops[0]}: stopping')
            if node is not None:
                close = getattr(node, 'close', None)
                if close is not None:
                    close()
                if executor is not None:
                    executor.remove_node(node)
                    executor.shutdown(timeout_sec=1.0)
                node.destroy_node()
            if rclpy.ok():
                rclpy.shutdown()
            if len(stops) > 1:
                print(f'{prog}: {len(stops) - 1} further stop signal(s) during the clean-up '
                      'ignored', file=sys.stderr)
            if stops:
                # Python's finalisation puts SIG_DFL back wherever a Python handler was set (not
                # where SIG_IGN is): a late copy of the signal would then kill the process while
                # the middleware shuts down (exit -2, seen with Jazzy's slower Fast DDS 2).
                for name in STOP_SIGNALS:
                    signal.signal(getattr(signal, name), signal.SIG_IGN)
        return int(code or 0)
    finally:
        # Stopped by a signal: the process is ending, and a late copy of the signal (launch
        # sends its own after the terminal's) must not find Python's default (SIG_IGN above).
        if not stops:
            for name, handler in previous.items():
                signal.signal(getattr(signal, name), handler)


def _executor(node, default):
    """The executor of ``node``: rclpy's C++ events executor (``rclpy.experimental``, in rclpy
    9 and 7.1) where the node asks for it (``EVENTS_EXECUTOR = True``: the Python executor's own
    cost per callback was about half of an agent's CPU per slot), else ``default``.
    ``UAV_WET_EXECUTOR=single`` gives every node the Python executor. Every node of this
    package asks for it (the world since its message-info readers work under it, and its guard
    condition became a timer). A node that removes readers while it runs (``REMOVES_READERS``:
    the world's latched command readers) gets ``default`` on rclpy 7 (Jazzy), whose events
    executor takes SIGSEGV when a waitable is removed while it spins."""
    choice = os.environ.get('UAV_WET_EXECUTOR', '')  # 'single': the Python one everywhere
    if choice != 'single' and getattr(node, 'EVENTS_EXECUTOR', False):
        from uav_wet_ros.wire.subscriptions import NATIVE
        if getattr(node, 'REMOVES_READERS', False) and not NATIVE:
            return default()  # rclpy 7's (Jazzy) dies (SIGSEGV) when a waitable is removed
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            return default()
        return EventsExecutor()
    return default()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]


def process_start_wall() -> float | None:
    """Wall-clock time (s since the epoch, about 10 ms resolution) at which this process
    started, from Linux ``/proc``; ``None`` elsewhere."""
    try:
        now = time.time()
        uptime = float(Path('/proc/uptime').read_text().split()[0])
        ticks = int(Path('/proc/self/stat').read_text().rsplit(')', 1)[1].split()[19])
    except (OSError, ValueError, IndexError):
        return None
    return now - (uptime - ticks / os.sysconf('SC_CLK_TCK'))  # stat field 22: start after boot


class Durations:
    """The latest ``keep`` durations (s) in a ring allocated and touched once: a deque of
    100,000 Python floats grew a node by ~3 MiB until full (the soak's first 13 minutes). Its
    statistics (:meth:`stats_ms`, :meth:`total`) need no order, so they work on the ring and one
    preallocated scratch copy: ``np.roll`` and ``np.percentile`` of the full ring made ~6
    temporaries of 800 kB per episode, which glibc then served from the main heap (the world's
    RSS stepped by ~5 MiB once the ring was full, near the soak's 1,150th episode)."""

    def __init__(self, keep: int = 100_000):
        self._ring = np.full(keep, np.nan)
        self._scratch = np.full(keep, np.nan)
        self._n = 0

    def append(self, seconds: float) -> None:
        self._ring[self._n % len(self._ring)] = seconds
        self._n += 1

    def __len__(self) -> int:
        return min(self._n, len(self._ring))

    def values(self) -> np.ndarray:
        """The durations held (oldest first once the ring has wrapped; a new array then)."""
        if self._n <= len(self._ring):
            return self._ring[:self._n]
        return np.roll(self._ring, -(self._n % len(self._ring)))

    def total(self) -> float:
        return float(self._ring[:len(self)].sum())

    def stats_ms(self) -> dict[str, float | None]:
        """:func:`percentiles_ms` of the durations held, in the scratch copy."""
        n = len(self)
        if not n:
            return percentiles_ms(())
        held, work = self._ring[:n], self._scratch[:n]
        np.copyto(work, held)
        p50, p99 = np.percentile(work, (50, 99), overwrite_input=True)
        return {'p50_ms': 1e3 * float(p50), 'p99_ms': 1e3 * float(p99),
                'mean_ms': 1e3 * float(held.mean()), 'max_ms': 1e3 * float(held.max())}


def percentiles_ms(seconds: Sequence[float] | Durations) -> dict[str, float | None]:
    """p50 / p99 / mean / max of durations in ms (``None`` without samples)."""
    if isinstance(seconds, Durations):
        return seconds.stats_ms()
    if not len(seconds):
        return {'p50_ms': None, 'p99_ms': None, 'mean_ms': None, 'max_ms': None}
    a = 1e3 * np.asarray(seconds)
    return {'p50_ms': float(np.percentile(a, 50)), 'p99_ms': float(np.percentile(a, 99)),
            'mean_ms': float(a.mean()), 'max_ms': float(a.max())}


# -- the parameter services ----------------------------------------------------------------------
def serve_parameters(node, log_every_s: float = 5.0) -> Any:
    """Start ``node``'s parameter services (``ros2 param``), every request taken as untrusted
    input: a request that rclpy's own services would let raise out of the node (a parameter
    type that is no parameter type, a value of the wrong kind) or would accept (an empty or
    undeclared name) is answered with a failed result naming what is wrong, counted in
    ``node.refused_requests`` and logged once per ``log_every_s`` per kind; nothing a request
    holds raises out of the node. Returns the service object."""
    from rcl_interfaces.msg import ParameterType, SetParametersResult
    from rclpy.parameter import Parameter
    from rclpy.parameter_service import ParameterService


    types = {v for k, v in vars(ParameterType).items() if k.startswith('PARAMETER_')}
    node.refused_requests = {}
    throttle = Throttle(log_every_s)

    def refuse(kind: str, why: str) -> SetParametersResult:
        node.refused_requests[kind] = node.refused_requests.get(kind, 0) + 1
        held = throttle.allow(kind, time.monotonic())
        if held is not None:
            more = f' ({held} more since the last)' if held else ''
            node.get_logger().warning(f'parameter request refused: {why}{more}')
        return SetParametersResult(successful=False, reason=why)

    def checked(msg: Any) -> tuple[Any, SetParametersResult | None]:
        """(Parameter, None) of a request's parameter message, or (None, the failed result)."""
        name = str(msg.name)
        if not name:
            return None, refuse('empty name', 'a parameter without a name')
        if not node.has_parameter(name):
            return None, refuse('undeclared', f'{name!r} is not a parameter of this node '
                                              '(ros2 param list names them)')
        if msg.value.type not in types or msg.value.type == ParameterType.PARAMETER_NOT_SET:
            return None, refuse('bad type', f'{name}: {msg.value.type} is not a parameter type '
                                            'to set (bool, integer, double, string, or arrays)')
        try:
            return Parameter.from_parameter_msg(msg), None
        except Exception as exc:  # noqa: BLE001 (what a request holds must not raise)
            return None, refuse('malformed', f'{name}: {exc}')

    def attempt(params: list) -> SetParametersResult:
        try:
            return node.set_parameters_atomically(params)
        except Exception as exc:  # noqa: BLE001 (rclpy's own checks raise for some values)
            return refuse('refused value', f'{", ".join(p.name for p in params)}: '
                                           f'{str(exc).splitlines()[0] if str(exc) else exc!r}')

    def safe(kind: str, call: Callable[[Any, Any], Any], request: Any, response: Any) -> Any:
        try:
            return call(request, response)
        except Exception as exc:  # noqa: BLE001 (what a request holds must not raise)
            refuse(kind, f'{kind}: {exc}')
            return type(response)()

    class Guarded(ParameterService):
        def _describe_parameters_callback(self, request: Any, response: Any) -> Any:
            return safe('describe', super()._describe_parameters_callback, request, response)

        def _get_parameters_callback(self, request: Any, response: Any) -> Any:
            return safe('get', super()._get_parameters_callback, request, response)

        def _get_parameter_types_callback(self, request: Any, response: Any) -> Any:
            return safe('get types', super()._get_parameter_types_callback, request, response)

        def _list_parameters_callback(self, request: Any, response: Any) -> Any:
            return safe('list', super()._list_parameters_callback, request, response)

        def _set_parameters_callback(self, request: Any, response: Any) -> Any:
            for msg in request.parameters:
                param, failed = checked(msg)
                response.results.append(failed if failed is not None else attempt([param]))
            return response

        def _set_parameters_atomically_callback(self, request: Any, response: Any) -> Any:
            params = []
            for msg in request.parameters:
                param, failed = checked(msg)
                if failed is not None:
                    response.result = failed
                    return response
                params.append(param)
            response.result = attempt(params)
            return response

    return Guarded(node)
