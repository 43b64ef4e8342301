"""What the uav-wet nodes share: topic names, QoS, the slot-tagged array layout, and the
``main()`` wrapper that turns bad input into one-line errors (the nodes' parameters:
:mod:`uav_wet_ros.parameters`).

Topic/type/field mapping (the README's table, every name relative to the node's namespace):

============================ ======================================== ============================
topic                        type                                     data
============================ ======================================== ============================
``iot/hoe``                  std_msgs/Float64MultiArray               H_1..H_I (length I)
``iot/battery``              std_msgs/Float64MultiArray               B_1..B_I mW*s (length I)
``iot/positions``            std_msgs/Float64MultiArray (latched)     tag + x_1, y_1, .. (I x 2)
``uav<k>/device_positions``  std_msgs/Float64MultiArray (latched)     the same, for agent k
``uav<k>/observation``       std_msgs/Float64MultiArray (latched)     tag + s_u (M = 2I + 3)
``uav<k>/team_state``        std_msgs/Float64MultiArray (latched)     tag + every UAV's x, y, B_u
                                                                      (U x 3), for agent k
``uav<k>/command``           std_msgs/Float64MultiArray (latched)     tag + speed m/s, heading rad,
                                                                      wet_raw (WET on iff >= 0)
``uav<k>/pose``              geometry_msgs/PoseStamped, frame world   x, y, altitude; yaw = heading
``uav<k>/battery``           sensor_msgs/BatteryState                 percentage = B_u / B_u^max
``global/observation``       std_msgs/Float64MultiArray (latched)     tag + o (U x M), t = 0..T
``global/action``            std_msgs/Float64MultiArray (latched)     tag + (U x 4): applied a,
                                                                      substituted 0/1
``global/reward``            std_msgs/Float64MultiArray (latched)     tag + r (U)
``/clock``                   rosgraph_msgs/Clock                      sim time: slot_length per
                                                                      state published, over the
                                                                      world's life (never
                                                                      decreases)
``markers``                  visualization_msgs/MarkerArray           devices, UAVs, WET discs
``world/params_digest``      std_msgs/String (latched)                the world's Params.digest()
``world/params``             std_msgs/String (latched)                the world's parameters (a
                                                                      parameter-file YAML): a
                                                                      recorded bag carries its
                                                                      scenario
``/training/actor``          std_msgs/UInt8MultiArray (latched)       controller -> agents: actor
                                                                      weights, safetensors bytes
                                                                      (uav_wet.marl.weights)
``/training/version``        std_msgs/Int64 (latched)                 that broadcast's version
``uav<k>/policy_version``    std_msgs/Int64 (latched)                 the version agent k acts
                                                                      with (0: a policy file)
============================ ======================================== ============================

Pose, battery and markers are for displays and are built only while someone subscribes.
*Tagged* arrays start with the three numbers ``[run, episode, slot]`` and say so with
``layout.data_offset = 3``; ``layout.dim`` describes the payload after them. ``run`` is a random
id the world draws when it starts, so nothing from an earlier world process (latched samples
survive in the other nodes) is ever taken for the current one. *Latched* means reliable +
transient-local: a node that joins late, or restarts, still receives the last sample(s), which
is the start-up handshake (early volatile messages are lost).
"""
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
from uav_wet_ros.arrays import packed, plain_array, TAG, tagged_array, untag  # noqa: F401

SAFE_ACTION = (0.0, 0.0, -1.0)  # hover, WET off (docs/model.md: C_u = 1 iff wet_raw >= 0)

# Relative topic names (docs/interfaces.md, ROS 2 graph); the world adds uav<k>/ in front of
# the per-UAV ones, an agent started in namespace /uav<k> uses them as they are.
HOE = 'iot/hoe'
DEVICE_BATTERY = 'iot/battery'
DEVICE_POSITIONS = 'iot/positions'
DEVICE_POSITIONS_UAV = 'device_positions'  # the same map, under each UAV's namespace
OBSERVATION = 'observation'
TEAM_STATE = 'team_state'  # every UAV's [x, y, B_u] of the slot, under each UAV's namespace
COMMAND = 'command'
POSE = 'pose'
BATTERY = 'battery'
GLOBAL_OBSERVATION = 'global/observation'
GLOBAL_ACTION = 'global/action'
GLOBAL_REWARD = 'global/reward'
CLOCK = '/clock'  # absolute: where every ROS 2 node with use_sim_time listens
MARKERS = 'markers'
WORLD_DIGEST = 'world/params_digest'
WORLD_PARAMS = 'world/params'
TRAINING_ACTOR = '/training/actor'  # absolute: one controller serves every simulator namespace
TRAINING_VERSION = '/training/version'
POLICY_VERSION = 'policy_version'
FRAME = 'world'


def uav_topic(k: int, name: str) -> str:
    """The world's name for UAV ``k``'s topic ``name`` (``uav0/observation``)."""
    return f'uav{k}/{name}'


def sim_topic(sim: str, name: str) -> str:
    """A world's topic ``name`` seen from the root namespace: ``/sim0/global/reward`` for
    simulator namespace ``/sim0``, ``name`` itself for '' (the controller's own namespace)."""
    return f'{sim.rstrip("/")}/{name}' if sim else name


# What a world keeps of its experience topics (global/*, transient-local) and of its device maps
# (iot/positions), so that a controller that was down gets the slots produced meanwhile when it
# comes back (de-duplicated by run, episode, slot): the latest OUTAGE_SLOTS slots and the latest
# OUTAGE_MAPS maps (a keep-last depth, no lifespan). The cover in time is OUTAGE_SLOTS over the
# world's slot rate: 52 s at ~316 slots/s (training scenario, lockstep), 19.5 s at ~840 (the test
# scenario under `up --train`, where a 10 s SIGKILL and the restart took ~14 s to the restarted
# controller's readers). A count, not a time: Fast DDS lets a lifespan-bound history's memory
# grow for a long time after it holds its lifespan's worth of samples, a depth-bound one is flat
# once full (scripts/dds_history_memory.py, one writer of 3 topics at 3,160 samples/s: lifespan
# 3 s, heap in use 32.0 MiB at 4 s, 45.6 at 8 s, 53.5 from 18 s; depth 9,000, no lifespan: 30.4
# MiB from 4 s on), so the 30 s lifespan used before grew the world by 14.6 % over a 30-minute
# soak (now +0.7 %). The cost: ~1.6 kB of the world's heap per slot kept (training scenario),
# full after ~52 s at ~316 slots/s. OUTAGE_MAPS covers the slot history for episodes of 16 slots
# or more.
OUTAGE_SLOTS, OUTAGE_MAPS = 16384, 1024
# The controller's readers of those topics are deeper than the world's histories: a restarted
# controller receives the whole backlog while the world goes on publishing, and takes it more
# slowly than it comes (21,900 slots by the time it had taken it, at ~840 slots/s); a reader as
# deep as the world's history dropped the oldest samples it had not taken yet (the down test
# lost the last 39 slots of an episode). A reader holds only what it has not taken: in a steady
# run it is near empty (the soak's controller: +1.7 %).
BACKLOG_SLOTS, BACKLOG_MAPS = 4 * OUTAGE_SLOTS, 4 * OUTAGE_MAPS
# Depth of the readers of per-slot topics that another process could also publish on (a UAV's
# command, observation, team state, device map): a keep-last history is shared by all writers,
# so with depth 1 a forged sample arriving just after the real one pushed it out before it was
# taken (measured: UAV 0 missed 6 of 60 slots under a forger sending 2 per slot).
READER_DEPTH = 16


def qos_latched(depth: int = 1):
    """Reliable, transient-local, keep-last ``depth``: late joiners get the last samples."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def qos_outage(depth: int = OUTAGE_SLOTS):
    """The world's ``global/*`` and device-map writers: latched, the latest ``depth`` samples
    (:data:`OUTAGE_SLOTS`, :data:`OUTAGE_MAPS`); no lifespan (the comment above says why)."""
    return qos_latched(depth)


def qos_stream(depth: int = 10):
    """Reliable, volatile, keep-last ``depth``: per-slot state for displays and tools."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def sim_time(seconds: float):
    """A builtin_interfaces/Time of ``seconds`` (rounded to the nanosecond)."""
    from builtin_interfaces.msg import Time
    return Time(sec=(ns := int(round(seconds * 1e9))) // 10**9, nanosec=ns % 10**9)


def new_run_id() -> int:
    """A random id for one world process (fits a float64 exactly)."""
    return int.from_bytes(os.urandom(4), 'little') & 0x7FFFFFFF or 1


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
    from uav_wet_ros.dds import dds_environment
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
    package asks for it (the world since its message-info readers work under it,
    origin.info_subscription, and its guard condition became a timer)."""
    choice = os.environ.get('UAV_WET_EXECUTOR', '')  # 'single': the Python one everywhere
    if choice != 'single' and getattr(node, 'EVENTS_EXECUTOR', False):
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
