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


# -- managed (lifecycle) nodes ------------------------------------------------------------------
class Managed:
    """The lifecycle of a uav-wet node (a ``rclpy.lifecycle.LifecycleNode``, this class first
    among its bases; ``ros2 lifecycle get|set|nodes`` work with it). The node class provides:

    * ``configure()``: its parameters, policy and files (every check that can fail, failing
      with :class:`UserError` and its one-line reason) and its endpoints and timers, none of
      which runs yet;
    * ``activate()`` / ``deactivate()``: start and pause its work (the world's slots, an agent's
      decisions, the controller's recording);
    * ``cleanup()`` (optional): let go of files; the endpoints and timers that ``configure``
      made are destroyed here (also after a ``configure`` that failed);
    * ``health_report()``: its beat on /diagnostics (:mod:`uav_wet_ros.health`), asked only
      once configured.

    :meth:`managed_init` (end of ``__init__``) declares ``autostart`` (default true: the node
    configures and activates itself at start, as ``ros2 run`` expects; false: it waits
    unconfigured for the system_manager or ``ros2 lifecycle set``) and starts the heartbeat,
    which beats in every state. The shutdown transition deactivates; the process's clean-up
    (``close``) is :func:`run_node`'s."""

    configured = False
    active = False
    config_error: BaseException | None = None
    can_remove = True  # whether readers may be destroyed while the node spins (run_node)

    def managed_init(self) -> None:
        from uav_wet_ros import health
        from uav_wet_ros import parameters as prm

        self.autostart = prm.declare(self, 'autostart', True, 'configure and activate at '
                                     'start (false: wait for the system_manager or ros2 '
                                     'lifecycle set)')
        self._made: set = set()
        self.health = health.Health(self, self._managed_report)

    def lifecycle_state(self) -> str:
        return str(self._state_machine.current_state[1])

    def _managed_report(self) -> tuple[int, str, dict]:
        from uav_wet_ros import health

        state = self.lifecycle_state()
        if not self.configured:
            if self.config_error is not None:
                return health.ERROR, f'configure failed: {_first_line(self.config_error)}', \
                    {'state': state}
            return health.OK, state, {'state': state}
        level, message, values = self.health_report()
        return level, message if self.active else f'{state}: {message}', \
            {'state': state, **values}

    def on_configure(self, state: Any) -> Any:
        from rclpy.lifecycle import TransitionCallbackReturn

        before = _entities(self)
        self.config_error = None
        self.health.beat()  # 'configuring': the manager allows a transition its own timeout
        try:
            self.configure()
        except Exception as exc:  # noqa: BLE001 (reported: rclpy would swallow it)
            self.config_error = exc
            _destroy(self, _entities(self) - before)
            if not getattr(self, '_starting', False):  # at start run_node prints it
                self.get_logger().error(f'configure failed: {_first_line(exc)}')
            return TransitionCallbackReturn.FAILURE
        self._made = _entities(self) - before
        self.configured = True
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: Any) -> Any:
        return self._step('activate', True)

    def on_deactivate(self, state: Any) -> Any:
        return self._step('deactivate', False)

    def _step(self, name: str, active: bool) -> Any:
        from rclpy.lifecycle import TransitionCallbackReturn

        self.health.beat()  # 'activating', 'deactivating'
        try:
            getattr(self, name)()
        except Exception as exc:  # noqa: BLE001
            self.get_logger().error(f'{name} failed: {type(exc).__name__}: {exc}')
            return TransitionCallbackReturn.FAILURE
        self.active = active
        self.get_logger().info('active' if active else 'inactive (paused)')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: Any) -> Any:
        from rclpy.lifecycle import TransitionCallbackReturn

        if not self.can_remove:
            self.get_logger().error("cleanup refused: this rclpy's events executor cannot "
                                    'destroy readers while it spins (rclpy 7); stop the node')
            return TransitionCallbackReturn.FAILURE
        cleanup = getattr(self, 'cleanup', None)
        if cleanup is not None:
            cleanup()
        _destroy(self, self._made)
        self._made = set()
        self.configured = False
        self.get_logger().info('unconfigured')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: Any) -> Any:
        from rclpy.lifecycle import TransitionCallbackReturn

        if self.active:
            self._step('deactivate', False)
        return TransitionCallbackReturn.SUCCESS

    def start(self) -> None:
        """``autostart``: configure and activate now; raises the configure error (a
        :class:`UserError` is the one-line error of an exit with status 2)."""
        from rclpy.lifecycle import TransitionCallbackReturn

        self._starting = True
        try:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise self.config_error or UserError('configure failed')
        finally:
            self._starting = False
        if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            raise UserError('activate failed (see the log)')


def _entities(node: Any) -> set:
    """What a node holds that configure may have made: (kind, object) pairs; of its waitables
    only this package's readers (the others are the event handlers of publishers and
    subscriptions, which rclpy destroys with them)."""
    from uav_wet_ros.wire.subscriptions import InfoSubscription

    return {*(('pub', x) for x in node.publishers), *(('sub', x) for x in node.subscriptions),
            *(('timer', x) for x in node.timers), *(('client', x) for x in node.clients),
            *(('service', x) for x in node.services),
            *(('waitable', x) for x in node.waitables if isinstance(x, InfoSubscription))}


def _destroy(node: Any, made: set) -> None:
    from uav_wet_ros.wire.subscriptions import drop_reader, InfoSubscription

    for kind, x in made:
        if kind == 'pub':
            node.destroy_publisher(x)
        elif kind == 'sub' or isinstance(x, InfoSubscription):
            drop_reader(node, x)
        elif kind == 'timer':
            node.destroy_timer(x)
        elif kind == 'client':
            node.destroy_client(x)
        elif kind == 'service':
            node.destroy_service(x)


# -- main ----------------------------------------------------------------------------------------
STOP_SIGNALS = ('SIGINT', 'SIGTERM', 'SIGHUP')  # SIGHUP: the terminal closed
STOP_DEADLINE_S = 10.0  # from the first stop request to the end of the clean-up
DEADLINE_ENV = 'UAV_WET_STOP_DEADLINE_S'
DEADLINE_STATUS = 3  # the exit status of a node that missed its stop deadline
HARD_DEADLINE_EXTRA_S = 2.0  # then SIGALRM ends it, whatever holds the interpreter
HANG_ENV = 'UAV_WET_TEST_HANG_AFTER_S'  # a test hook: block the callback thread after N s


class Stopper:
    """The stop requests of a node process, taken by a thread of their own: the stop signals'
    handler is Python's C-level one with a wakeup file (``signal.set_wakeup_fd``), which that
    handler writes to in whichever thread the signal arrives, at once; this thread reads it. So
    a stop is seen even while the main thread is stuck in a callback or inside the middleware,
    where a Python signal handler would never run. It also stops the node when the parent
    process that started it (``uav-wet up``, ``ros2 launch``, ``ros2 run``) is gone (the
    process was reparented), and, :attr:`deadline_s` after the first request, ends the process
    with :data:`DEADLINE_STATUS` and one line on stderr if the clean-up has not finished by
    then (:data:`HARD_DEADLINE_EXTRA_S` later SIGALRM ends it, should the interpreter be held).

    ``requests`` lists the requests (signal names, ``parent exited``) in order; the spin loop
    stops at the first. Construct in the main thread."""

    def __init__(self, prog: str, deadline_s: float = STOP_DEADLINE_S):
        import signal
        import threading

        self.prog, self.deadline_s = prog, float(deadline_s)
        self.requests: list[str] = []
        self.first_at: float | None = None
        self.parent = os.getppid()  # 1: started by init (nothing to watch)
        self._read, self._write = os.pipe2(os.O_NONBLOCK | os.O_CLOEXEC)
        self._handlers = {name: signal.signal(getattr(signal, name), _noop)
                          for name in STOP_SIGNALS}
        self._wakeup = signal.set_wakeup_fd(self._write, warn_on_full_buffer=False)
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._watch, name='uav-wet-stopper', daemon=True)
        self._thread.start()

    def request(self, why: str) -> None:
        if self.first_at is None:
            import signal

            self.first_at = time.monotonic()
            # A backstop this thread needs no interpreter for: should the main thread hold the
            # GIL inside a C call past the deadline, SIGALRM's default action ends the process.
            signal.setitimer(signal.ITIMER_REAL, self.deadline_s + HARD_DEADLINE_EXTRA_S)
        self.requests.append(why)

    def _watch(self) -> None:
        import select
        import signal

        while not self._done.is_set():
            ready, _, _ = select.select([self._read], [], [], 0.2)
            if ready:
                try:
                    data = os.read(self._read, 64)
                except BlockingIOError:
                    data = b''
                for signo in data:
                    try:
                        self.request(signal.Signals(signo).name)
                    except ValueError:
                        pass
            elif (self.parent > 1 and os.getppid() != self.parent
                  and 'parent exited' not in self.requests):
                self.request('parent exited')
            if self.first_at is not None and \
                    time.monotonic() - self.first_at > self.deadline_s:
                os.write(2, f'{self.prog}: did not stop within {self.deadline_s:g} s of '
                            f'{self.requests[0]} (a callback or the middleware is stuck); '
                            f'leaving with status {DEADLINE_STATUS}\n'.encode())
                os._exit(DEADLINE_STATUS)

    def close(self) -> None:
        """Stop watching. A node run inside another program (a test) gets that program's
        handlers back; a process stopped by a request keeps ignoring the stop signals until it
        exits (a late copy, such as launch's after the terminal's, must not find Python's
        default handler, which its finalisation puts back)."""
        import signal

        self._done.set()
        self._thread.join()
        signal.set_wakeup_fd(self._wakeup)
        for name, handler in self._handlers.items():
            signal.signal(getattr(signal, name),
                          signal.SIG_IGN if self.requests else handler)
        os.close(self._read)
        os.close(self._write)


def _noop(signum, frame) -> None:
    """The Python half of a stop signal's handler: nothing (the :class:`Stopper` thread takes
    the signal from the wakeup file)."""


def _deadline_s() -> float:
    try:
        value = float(os.environ.get(DEADLINE_ENV, STOP_DEADLINE_S))
    except ValueError:
        value = STOP_DEADLINE_S
    return value if 0.0 < value < 3600.0 else STOP_DEADLINE_S


def _hang_hook(node) -> None:
    """:data:`HANG_ENV` (tests only): a timer that blocks the callback thread for good after
    that many seconds, as a callback stuck in the middleware would."""
    try:
        after = float(os.environ.get(HANG_ENV, ''))
    except ValueError:
        return
    import threading

    node.get_logger().warning(f'{HANG_ENV}: the callback thread blocks in {after:g} s')
    node.create_timer(after, lambda: threading.Event().wait())


def run_node(prog: str, make_node: Callable[[], Any], args: list[str] | None = None) -> int:
    """``main()`` of every node: init rclpy, build the node, spin until a stop request (or until
    the node's ``finished`` future, if it has one, completes with the exit status), then clean
    up: the node's ``close()`` (the controller's last checkpoint), ``destroy_node``, shutdown.

    The stop requests are SIGINT, SIGTERM, SIGHUP and the death of the parent process, taken
    by a :class:`Stopper` (not rclpy's handler, ``SignalHandlerOptions.NO``: it shut the context
    down under a running callback, and a second SIGINT, which a terminal's Ctrl-C under ``ros2
    launch`` sends, raised ``KeyboardInterrupt`` in the middle of the clean-up). The first asks
    the spin loop to stop after the callback in progress; later ones are counted and ignored,
    so ``close()`` completes; a stop exits 0 without a traceback, unless the clean-up misses
    the stop deadline (``UAV_WET_STOP_DEADLINE_S``, default 10 s): then the process leaves at
    once with status 3. Bad parameters or files end the process with one line on stderr and
    exit status 2. Fast DDS reads :data:`FASTDDS_PROFILES` unless
    ``FASTDDS_DEFAULT_PROFILES_FILE`` names another profile file."""
    # Before rclpy creates the DDS participant: loopback-only sockets where discovery is to stay
    # on this host, and faster discovery of nodes that join late.
    from uav_wet_ros.wire.dds import dds_environment
    os.environ.update(dds_environment(dict(os.environ)))
    import rclpy
    from rclpy.exceptions import InvalidParameterTypeException, ParameterException
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.task import Future

    stopper = Stopper(prog, _deadline_s())
    stops = stopper.requests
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
            _hang_hook(node)
            executor = _executor(node, SingleThreadedExecutor)
            if isinstance(node, Managed):
                from uav_wet_ros.wire.subscriptions import NATIVE
                node.can_remove = NATIVE or isinstance(executor, SingleThreadedExecutor)
                if node.autostart:
                    node.start()
            executor.add_node(node)
            finished = getattr(node, 'finished', None)
            # Look at the stop requests at least every 0.1 s. The events executor runs for up
            # to 0.1 s per call (its spin_once takes one callback, and the loop around it cost
            # more than the callbacks).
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
            beat = getattr(node, 'health', None)
            if beat is not None:
                beat.farewell(stops[0] if stops else getattr(node, 'farewell_reason', '')
                              or f'exit status {code}')
            if node is not None:
                close = getattr(node, 'close', None)
                if close is not None and getattr(node, 'configured', True):
                    close()
                if executor is not None:
                    executor.remove_node(node)
                    executor.shutdown(timeout_sec=1.0)
                node.destroy_node()
            if rclpy.ok():
                rclpy.shutdown()
            if len(stops) > 1:
                print(f'{prog}: {len(stops) - 1} further stop request(s) during the clean-up '
                      'ignored', file=sys.stderr)
        return int(code or 0)
    finally:
        stopper.close()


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

    def last(self) -> float | None:
        """The latest duration (``None`` before the first)."""
        return float(self._ring[(self._n - 1) % len(self._ring)]) if self._n else None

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
