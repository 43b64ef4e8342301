"""SROS2 access control for the graph: one enclave per process
(``<root>/<key>``: ``/uav_wet/world``, ``/uav_wet/uav0``, ..., ``/uav_wet/controller``) and a
policy saying what each may publish and subscribe, generated from the node descriptions of
:mod:`uav_wet_ros.system.graph` (``uav-wet up ... --sros2-policy FILE``). A UAV's agent may publish
only its own command, only the world may publish observations, records and the clock, only the
controller the actor weights.

With a ROS 2 install whose Fast DDS has the security plugins::

    ros2 security create_keystore keys
    ros2 security generate_artifacts -k keys -p policy.xml
    export ROS_SECURITY_KEYSTORE=$PWD/keys ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce
    uav-wet up ... --enclave-root /uav_wet        # or: ros2 launch ... enclave_root:=/uav_wet

The PyPI wheels' Fast DDS is built without them (``ROS_SECURITY_ENABLE=true`` fails with "This
Fast DDS version doesn't have the security libraries"), so this is not exercised here: a test
checks that the policy allows what each node of a running graph does and no more topics.
"""
from __future__ import annotations

from xml.sax.saxutils import escape

from uav_wet_ros.system import graph
from uav_wet_ros.system.graph import enclave, NodeSpec
from uav_wet_ros.wire import topics as itf
from uav_wet_ros.wire.topics import (
    AGENT,
    CONTROLLER,
    MANAGER,
    RECORDER,
    RECORDER_READER,
    VIEW,
    WORLD,
)

DEFAULT_ROOT = graph.DEFAULT_ENCLAVE_ROOT
# What every rclpy node does: log, announce parameter changes, serve its parameters.
COMMON_PUBLISH = ('/rosout', '/parameter_events')
COMMON_SUBSCRIBE = ('/parameter_events', '/clock')
PARAMETER_SERVICES = tuple(f'~/{name}' for name in (
    'describe_parameters', 'get_parameter_types', 'get_parameters', 'list_parameters',
    'set_parameters', 'set_parameters_atomically', 'get_type_description'))
# What a lifecycle node serves (ros2 lifecycle, the system_manager) and announces.
LIFECYCLE_SERVICES = tuple(f'~/{name}' for name in (
    'change_state', 'get_state', 'get_available_states', 'get_available_transitions',
    'get_transition_graph'))


def _abs(namespace: str, name: str) -> str:
    return name if name.startswith('/') else f'/{namespace}/{name}'.replace('//', '/')


def topics(spec: NodeSpec, n_uavs: int) -> tuple[list[str], list[str]]:
    """``(publish, subscribe)``: the absolute topic names node ``spec`` may use."""
    ns = spec.namespace
    pub: list[str] = []
    sub: list[str] = []
    if spec.executable == WORLD:
        pub = [itf.HOE, itf.DEVICE_BATTERY, itf.DEVICE_POSITIONS, itf.GLOBAL_OBSERVATION,
               itf.GLOBAL_ACTION, itf.GLOBAL_REWARD, itf.WORLD_DIGEST, itf.WORLD_PARAMS,
               itf.CLOCK, itf.MARKERS]
        for k in range(n_uavs):
            pub += [itf.uav_topic(k, t) for t in (
                itf.TEAM_STATE, itf.DEVICE_POSITIONS_UAV, itf.OBSERVATION, itf.POSE, itf.BATTERY)]
            sub.append(itf.uav_topic(k, itf.COMMAND))
    elif spec.executable == AGENT:
        pub = [itf.COMMAND, itf.POLICY_VERSION]
        sub = [itf.DEVICE_POSITIONS_UAV, itf.TEAM_STATE, itf.OBSERVATION, itf.TRAINING_ACTOR]
    elif spec.executable == CONTROLLER:
        pub = [itf.TRAINING_ACTOR, itf.TRAINING_VERSION]
        for sim in spec.parameters.get('sims', ['']):
            sub += [itf.sim_topic(sim, t) for t in (
                itf.GLOBAL_OBSERVATION, itf.GLOBAL_ACTION, itf.GLOBAL_REWARD,
                itf.DEVICE_POSITIONS, itf.WORLD_DIGEST)]
    elif spec.executable == VIEW:
        sub = [itf.DEVICE_POSITIONS, itf.GLOBAL_ACTION, itf.GLOBAL_OBSERVATION]
    elif spec.executable == MANAGER:
        sub = [itf.DIAGNOSTICS]
    if spec.executable in itf.BEATING:
        pub.append(itf.DIAGNOSTICS)
    if spec.executable in itf.MANAGED:
        pub.append(f'{spec.fqn}/transition_event')
    return [_abs(ns, t) for t in pub], [_abs(ns, t) for t in sub]


def policy_xml(specs: list[NodeSpec], n_uavs: int, root: str = DEFAULT_ROOT) -> str:
    """The SROS2 policy (format 0.2.0) of the graph ``specs``; the recorder may subscribe to
    every topic the others publish."""
    allowed = {s.key: topics(s, n_uavs) for s in specs}
    everything = sorted({t for pub, _ in allowed.values() for t in pub} | set(COMMON_PUBLISH))
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<!-- SROS2 policy of the uav-wet graph: uav_wet_ros/system/sros2.py wrote it. -->',
             '<policy version="0.2.0">', '  <enclaves>']
    for s in specs:
        pub, sub = allowed[s.key]
        if s.executable == RECORDER:
            sub = everything
        nodes = [s.name] + ([RECORDER_READER] if s.executable == RECORDER else [])
        lines += [f'    <enclave path="{escape(enclave(s, root))}">', '      <profiles>']
        for node in nodes:
            lines += [f'        <profile ns="/{escape(s.namespace)}" node="{escape(node)}">']
            for kind, names in (('publish', [*COMMON_PUBLISH, *pub]),
                                ('subscribe', [*COMMON_SUBSCRIBE, *sub])):
                lines.append(f'          <topics {kind}="ALLOW">')
                lines += [f'            <topic>{escape(t)}</topic>'
                          for t in dict.fromkeys(names)]
                lines.append('          </topics>')
            served = [*PARAMETER_SERVICES,
                      *(LIFECYCLE_SERVICES if s.executable in itf.MANAGED else ())]
            lines.append('          <services reply="ALLOW">')
            lines += [f'            <service>{escape(t)}</service>' for t in served]
            lines.append('          </services>')
            if s.executable == MANAGER:  # it brings the managed nodes up
                lines.append('          <services request="ALLOW">')
                lines += [f'            <service>{escape(n)}/change_state</service>'
                          for n in s.parameters.get('nodes', []) if n]
                lines.append('          </services>')
            lines.append('        </profile>')
        lines += ['      </profiles>', '    </enclave>']
    lines += ['  </enclaves>', '</policy>', '']
    return '\n'.join(lines)
