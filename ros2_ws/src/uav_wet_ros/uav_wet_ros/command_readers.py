"""The world's readers of the UAVs' ``uav<k>/command`` topics, and who can still answer.

Each topic has a latched reader (the agents' commands, also one sent before the world matched
the agent). A volatile reader, which a default-QoS publisher (``ros2 topic pub``) matches and a
latched one cannot, is added once such a publisher is on the topic (looked for every
``WATCH_S`` s; it stays): with both readers always there, every agent's command came through
both, twice the world's work per command (a sample delivered by both counts once:
:class:`uav_wet_ros.inbox.CommandInbox`). ``can_answer(k)``: UAV k's command topic has a
publisher, asked of the graph once per slot (``new_slot``), not once per command.
"""
from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

from rclpy.expand_topic_name import expand_topic_name
from rclpy.qos import DurabilityPolicy
from std_msgs.msg import Float64MultiArray

from uav_wet_ros import interface as itf
from uav_wet_ros.origin import info_subscription

WATCH_S = 0.25  # s between two looks for a volatile command publisher


class CommandReaders:
    def __init__(self, node: Any, n_uavs: int, on_command: Callable[[int, bytes, dict], None],
                 clock: Any):
        self.node, self.on_command = node, on_command
        self.topics = [expand_topic_name(itf.uav_topic(k, itf.COMMAND), node.get_name(),
                                         node.get_namespace()) for k in range(n_uavs)]
        for k, topic in enumerate(self.topics):
            info_subscription(node, Float64MultiArray, topic, partial(on_command, k),
                              itf.qos_latched(itf.READER_DEPTH), raw=True)
        self.volatile: list = [None] * n_uavs
        self.answers: dict[int, bool] = {}  # can_answer of the slot in progress
        self.timer = node.create_timer(WATCH_S, self.watch, clock=clock)

    def new_slot(self) -> None:
        self.answers = {}

    def can_answer(self, k: int) -> bool:
        known = self.answers.get(k)
        if known is None:  # the C call: rclpy's count_publishers expands the name each time
            with self.node.handle:
                known = self.node.handle.get_count_publishers(self.topics[k]) > 0
            self.answers[k] = known
        return known

    def watch(self) -> None:
        for k, reader in enumerate(self.volatile):
            topic = self.topics[k]
            if reader is None and any(
                    i.qos_profile.durability == DurabilityPolicy.VOLATILE
                    for i in self.node.get_publishers_info_by_topic(topic)):
                self.volatile[k] = info_subscription(
                    self.node, Float64MultiArray, topic, partial(self.on_command, k),
                    itf.qos_stream(itf.READER_DEPTH), raw=True)
                self.node.get_logger().info(f'{topic}: a volatile publisher (default QoS, as '
                                            '`ros2 topic pub`): reading it too')
