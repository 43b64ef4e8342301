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
MANAGER = 'system_manager'  # watches every node's heartbeat on /diagnostics
BEATING = (WORLD, AGENT, CONTROLLER, MANAGER)  # the nodes that beat on /diagnostics
MANAGED = (WORLD, AGENT, CONTROLLER)  # lifecycle nodes (uav_wet_ros.node.Managed)
DIAGNOSTICS = '/diagnostics'  # every node's health (uav_wet_ros.health)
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
# (iot/positions), so that a controller that was away gets the slots produced meanwhile when it
# comes back (de-duplicated by run, episode, slot): the latest OUTAGE_SLOTS slots (the world's
# outage_slots parameter) and OUTAGE_MAPS maps. The cover in time is that count over the slot
# rate (~30 s at ~520 lockstep slots/s of the test scenario, ~70 s at ~225 of the training one).
# A keep-last depth, not a lifespan: Fast DDS lets a lifespan-bound history's memory grow long
# after it holds its lifespan's worth, a depth-bound one is flat once full
# (scripts/dds_history_memory.py measures both). About 1.6 kB of the world's heap per slot kept
# (training scenario). OUTAGE_MAPS covers the slot history for episodes of 16 slots or more.
OUTAGE_SLOTS, OUTAGE_MAPS = 16384, 1024
# The controller reads those topics deeper than the world keeps them: a restarted controller
# receives the whole backlog while the world goes on publishing and takes it more slowly than it
# comes; a reader only as deep as the world's history drops the oldest samples it has not taken.
# A reader holds only what it has not taken: in a steady run it is near empty.
BACKLOG_SLOTS, BACKLOG_MAPS = 4 * OUTAGE_SLOTS, 4 * OUTAGE_MAPS
# Depth of the readers of per-slot topics that another process could also publish on (a UAV's
# command, observation, team state, device map): a keep-last history is shared by all writers,
# so with depth 1 a forged sample arriving just after the real one pushes it out before it is
# taken (UAV 0 missed 6 of 60 slots under a forger sending 2 per slot at depth 1).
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


