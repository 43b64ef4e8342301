"""The world's display-only messages of a slot, for RViz and Foxglove (frame ``world``, metres):
``uav<k>/pose`` (geometry_msgs/PoseStamped: position at the flight altitude, heading of the last
move), ``uav<k>/battery`` (sensor_msgs/BatteryState: ``percentage`` = B_u / B_max, the unmodelled
fields NaN) and ``markers`` (visualization_msgs/MarkerArray). :class:`Display` builds each only
while the topic has a subscriber, and publishes them serialized: their changing fields are
written into the bytes of a :class:`~uav_wet_ros.wire.cdr_template.CdrTemplate` (a MarkerArray
built field by field in Python costs ~20x more to publish). No DDS here: it is fed publishers and
the state, and tested with stand-ins.

Marker namespaces: ``devices`` (cylinder per device, green once B_i >= B^thr, else yellow to red
as its HoE H_i grows to ``HOE_RED``), ``uavs`` (sphere per UAV at the flight altitude),
``charging`` (flat disc under each UAV whose WET was on in the slot just flown, radius = the
one-UAV charging radius, where the received power reaches P_sen).
"""
from __future__ import annotations

import math

from geometry_msgs.msg import PoseStamped
import numpy as np
from sensor_msgs.msg import BatteryState
from visualization_msgs.msg import Marker, MarkerArray

from uav_wet.params import Params
from uav_wet.sim.physics import charging_radius
from uav_wet.viz.palette import DISC, HOE_RED, hoe_rgba, SATISFIED, UAV  # noqa: F401 (re-exported)
from uav_wet_ros.wire.cdr_template import CdrTemplate, set_fields

FRAME = 'world'


def _marker(ns: str, k: int, kind: int, z: float, scale: tuple[float, float, float],
            rgba: tuple[float, float, float, float]) -> Marker:
    m = Marker()
    m.header.frame_id = FRAME
    m.ns, m.id, m.type, m.action = ns, k, kind, Marker.ADD
    m.pose.position.z = z
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = scale
    m.color.r, m.color.g, m.color.b, m.color.a = rgba
    return m


# What changes from slot to slot in each message (the rest is fixed when its template is made).
MARKER_FIELDS = ('header.stamp.sec', 'header.stamp.nanosec', 'pose.position.x',
                 'pose.position.y', 'color.r', 'color.g', 'color.b', 'color.a', 'action')
POSE_FIELDS = ('header.stamp.sec', 'header.stamp.nanosec', 'pose.position.x',
               'pose.position.y', 'pose.orientation.z', 'pose.orientation.w')
BATTERY_FIELDS = ('header.stamp.sec', 'header.stamp.nanosec', 'percentage',
                  'power_supply_health')


class MarkerBuilder:
    """The markers of a slot: :meth:`values` says what each marker holds, :meth:`serialized`
    writes that into the MarkerArray's bytes; ``charging_radius`` comes from the core."""

    def __init__(self, params: Params):
        self.params = params
        s = params.scenario
        self.radius = charging_radius(params)
        d = 2.0 * self.radius
        markers = [
            *(_marker('devices', i, Marker.CYLINDER, 0.5, (2.0, 2.0, 1.0), SATISFIED)
              for i in range(s.n_devices)),
            *(_marker('uavs', k, Marker.SPHERE, s.altitude, (2.0, 2.0, 1.0), UAV)
              for k in range(s.n_uavs)),
            *(_marker('charging', k, Marker.CYLINDER, 0.05, (d, d, 0.1), DISC)
              for k in range(s.n_uavs))]
        self.template = CdrTemplate(MarkerArray(markers=markers), [
            f'markers[{j}].{f}' for j in range(len(markers)) for f in MARKER_FIELDS])

    def values(self, stamp, uav_xy: np.ndarray, device_xy: np.ndarray,
               device_battery: np.ndarray, hoe: np.ndarray, wet: np.ndarray | None) -> list:
        """``uav_xy`` (U, 2), ``device_xy`` (I, 2), ``device_battery`` (I,), ``hoe`` (I,),
        ``wet`` (U,) of the last slot (``None`` before the first): the values of
        :data:`MARKER_FIELDS` of every marker (devices, UAVs, discs), in order."""
        thr = self.params.energy.device_threshold
        head = [int(stamp.sec), int(stamp.nanosec)]
        out: list = []
        for i in range(len(device_xy)):
            out += head + [float(device_xy[i, 0]), float(device_xy[i, 1]),
                           *hoe_rgba(hoe[i], device_battery[i], thr), Marker.ADD]
        for k in range(len(uav_xy)):
            out += head + [float(uav_xy[k, 0]), float(uav_xy[k, 1]), *UAV, Marker.ADD]
        for k in range(len(uav_xy)):
            on = wet is not None and wet[k] > 0 and self.radius > 0
            out += head + [float(uav_xy[k, 0]), float(uav_xy[k, 1]), *DISC,
                           Marker.ADD if on else Marker.DELETE]
        return out

    def serialized(self, *state) -> bytes:
        """The MarkerArray of ``state`` (the arguments of :meth:`values`), serialized."""
        return self.template.fill(self.values(*state))

    def build(self, *state) -> MarkerArray:
        """The same as a message object (slow: for tests and callers that want one)."""
        return self.template.message(self.values(*state))


def pose_values(stamp, xy: np.ndarray, heading: float) -> list:
    """:data:`POSE_FIELDS` of a UAV at ``xy`` (2,) m with yaw ``heading`` rad."""
    return [int(stamp.sec), int(stamp.nanosec), float(xy[0]), float(xy[1]),
            math.sin(0.5 * heading), math.cos(0.5 * heading)]


def battery_values(stamp, energy: float, capacity: float) -> list:
    """:data:`BATTERY_FIELDS` of a battery holding ``energy`` W*s of ``capacity``."""
    return [int(stamp.sec), int(stamp.nanosec), float(energy) / capacity,
            BatteryState.POWER_SUPPLY_HEALTH_GOOD if energy > 0 else
            BatteryState.POWER_SUPPLY_HEALTH_DEAD]


def _pose(altitude: float) -> PoseStamped:
    pose = PoseStamped()
    pose.header.frame_id = FRAME
    pose.pose.position.z = float(altitude)
    return pose


def _battery(k: int) -> BatteryState:
    bat = BatteryState()
    bat.header.frame_id = FRAME
    for name in ('voltage', 'temperature', 'current', 'charge', 'capacity', 'design_capacity'):
        setattr(bat, name, math.nan)
    bat.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_DISCHARGING
    bat.present = True
    bat.location = f'uav{k}'
    return bat


def pose_message(stamp, xy: np.ndarray, altitude: float, heading: float) -> PoseStamped:
    """A UAV's pose: ``xy`` (2,) m at ``altitude``, yaw ``heading`` rad."""
    return set_fields(_pose(altitude), POSE_FIELDS, pose_values(stamp, xy, heading))


def battery_message(stamp, k: int, energy: float, capacity: float) -> BatteryState:
    """UAV ``k``'s battery: ``energy`` W*s of ``capacity``; what the model has no notion of
    (voltage, current, charge, ...) is NaN, as sensor_msgs says for unmeasured fields."""
    return set_fields(_battery(k), BATTERY_FIELDS, battery_values(stamp, energy, capacity))


class Display:
    """Publishes the display messages of a slot on the topics that have a subscriber.

    ``poses`` and ``batteries`` are the U per-UAV publishers, ``markers`` the MarkerArray one
    (anything with ``publish`` and ``get_subscription_count``); ``show_markers`` switches the
    MarkerArray (the world's live ``markers`` parameter)."""

    def __init__(self, params: Params, poses: list, batteries: list, markers,
                 show_markers: bool = True):
        self.params = params
        self.poses, self.batteries, self.markers = poses, batteries, markers
        self.pose = CdrTemplate(_pose(params.scenario.altitude), list(POSE_FIELDS))
        self.battery = [CdrTemplate(_battery(k), list(BATTERY_FIELDS))
                        for k in range(len(batteries))]
        self.builder: MarkerBuilder | None = None
        self.show_markers(show_markers)

    def show_markers(self, on: bool) -> None:
        if on and self.builder is None:
            self.builder = MarkerBuilder(self.params)
        elif not on:
            self.builder = None

    def publish(self, stamp, uav_xy: np.ndarray, uav_battery: np.ndarray, heading: np.ndarray,
                device_xy: np.ndarray, device_battery: np.ndarray, hoe: np.ndarray,
                wet: np.ndarray | None) -> None:
        """One slot's state (one environment: ``uav_xy`` (U, 2), ``uav_battery`` (U,),
        ``heading`` (U,) of the last move, device arrays (I, ...), ``wet`` (U,) of the slot
        just flown or ``None``); ``stamp`` a builtin_interfaces/Time."""
        capacity = self.params.energy.uav_battery_max
        for k, (pub_pose, pub_battery) in enumerate(zip(self.poses, self.batteries)):
            if pub_pose.get_subscription_count() > 0:
                pub_pose.publish(self.pose.fill(pose_values(stamp, uav_xy[k], heading[k])))
            if pub_battery.get_subscription_count() > 0:
                pub_battery.publish(self.battery[k].fill(
                    battery_values(stamp, uav_battery[k], capacity)))
        if self.builder is not None and self.markers.get_subscription_count() > 0:
            self.markers.publish(self.builder.serialized(stamp, uav_xy, device_xy,
                                                         device_battery, hoe, wet))
