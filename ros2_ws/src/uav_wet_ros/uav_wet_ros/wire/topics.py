"""What the uav-wet nodes share on the wire: topic and node names, QoS profiles and depths, the
slot-tagged array layout and the simulator namespaces (every node's ``main()`` wrapper:
:mod:`uav_wet_ros.node`; the nodes' parameters: :mod:`uav_wet_ros.parameters`).

The topic table (names, types, data) is in docs/ros2.md, "Topics"; every name is relative to
the node's namespace unless it starts with ``/``. *Tagged* arrays start with the three numbers
``[run, episode, slot]`` and say so with ``layout.data_offset = 3``; ``layout.dim`` describes the
payload after them. ``run`` is a random id the world draws when it starts, so nothing from an
earlier world process (latched samples survive in the other nodes) is ever taken for the current
one. *Latched* means reliable + transient-local: a node that joins late, or restarts, still
receives the last sample(s), which is the start-up handshake (early volatile messages are lost).
"""
from __future__ import annotations

import os

SAFE_ACTION = (0.0, 0.0, -1.0)  # hover, WET off (docs/model.md: C_u = 1 iff wet_raw >= 0)

# Relative topic names (docs/ros2.md, "Topics"); the world adds uav<k>/ in front of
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

# Node names (= executable names) of the graph
WORLD, AGENT, CONTROLLER = 'world_sim', 'uav_agent', 'central_controller'
RECORDER, VIEW = 'recorder', 'viz'  # the observers: a rosbag2 recorder, the live view
RECORDER_READER = RECORDER + '_reader'  # the recorder's second node: its topics' readers
OBSERVERS = (RECORDER, RECORDER_READER, VIEW)  # nodes that only watch: no controller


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


