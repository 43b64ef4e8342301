"""The world's display-only messages of a slot, for RViz and Foxglove (frame ``world``, metres):
``uav<k>/pose`` (geometry_msgs/PoseStamped: position at the flight altitude, heading of the last
move), ``uav<k>/battery`` (sensor_msgs/BatteryState: ``percentage`` = B_u / B_max, the unmodelled
fields NaN) and ``markers`` (visualization_msgs/MarkerArray). :class:`Display` builds each only
while the topic has a subscriber (building them costs more than the model step). No DDS here: it
is fed publishers and the state, and tested with stand-ins.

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

from uav_wet.palette import DISC, HOE_RED, hoe_rgba, SATISFIED, UAV  # noqa: F401 (re-exported)
from uav_wet.params import Params
from uav_wet.sim.physics import charging_radius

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


class MarkerBuilder:
    """The markers of a slot. Built once and updated in place (message objects are costly to
    create in Python); ``charging_radius`` comes from the core."""

    def __init__(self, params: Params):
        self.params = params
        s = params.scenario
        self.radius = charging_radius(params)
        d = 2.0 * self.radius
        self.devices = [_marker('devices', i, Marker.CYLINDER, 0.5, (2.0, 2.0, 1.0), SATISFIED)
                        for i in range(s.n_devices)]
        self.uavs = [_marker('uavs', k, Marker.SPHERE, s.altitude, (2.0, 2.0, 1.0), UAV)
                     for k in range(s.n_uavs)]
        self.discs = [_marker('charging', k, Marker.CYLINDER, 0.05, (d, d, 0.1), DISC)
                      for k in range(s.n_uavs)]
        self.array = MarkerArray(markers=[*self.devices, *self.uavs, *self.discs])
        self._last: dict = {}  # what each marker holds now

    def build(self, stamp, uav_xy: np.ndarray, device_xy: np.ndarray, device_battery: np.ndarray,
              hoe: np.ndarray, wet: np.ndarray | None) -> MarkerArray:
        """``uav_xy`` (U, 2), ``device_xy`` (I, 2), ``device_battery`` (I,), ``hoe`` (I,),
        ``wet`` (U,) of the last slot (``None`` before the first). Only what changed since the
        last call is written into the messages (each field set costs a type check)."""
        thr = self.params.energy.device_threshold
        for m in self.array.markers:
            m.header.stamp = stamp
        for i, m in enumerate(self.devices):
            xy = (float(device_xy[i, 0]), float(device_xy[i, 1]))
            if self._last.get(('d', i)) != xy:
                self._last[('d', i)] = xy
                m.pose.position.x, m.pose.position.y = xy
            rgba = hoe_rgba(hoe[i], device_battery[i], thr)
            if self._last.get(('c', i)) != rgba:
                self._last[('c', i)] = rgba
                m.color.r, m.color.g, m.color.b, m.color.a = rgba
        for k, (uav, disc) in enumerate(zip(self.uavs, self.discs)):
            x, y = float(uav_xy[k, 0]), float(uav_xy[k, 1])
            if self._last.get(('u', k)) != (x, y):
                self._last[('u', k)] = (x, y)
                for m in (uav, disc):
                    m.pose.position.x, m.pose.position.y = x, y
            on = wet is not None and wet[k] > 0 and self.radius > 0
            action = Marker.ADD if on else Marker.DELETE
            if disc.action != action:
                disc.action = action
        return self.array


def pose_message(stamp, xy: np.ndarray, altitude: float, heading: float) -> PoseStamped:
    """A UAV's pose: ``xy`` (2,) m at ``altitude``, yaw ``heading`` rad."""
    pose = PoseStamped()
    pose.header.frame_id = FRAME
    pose.header.stamp = stamp
    pose.pose.position.x, pose.pose.position.y = float(xy[0]), float(xy[1])
    pose.pose.position.z = float(altitude)
    pose.pose.orientation.z = math.sin(0.5 * heading)
    pose.pose.orientation.w = math.cos(0.5 * heading)
    return pose


def battery_message(stamp, k: int, energy: float, capacity: float) -> BatteryState:
    """UAV ``k``'s battery: ``energy`` W*s of ``capacity``; what the model has no notion of
    (voltage, current, charge, ...) is NaN, as sensor_msgs says for unmeasured fields."""
    bat = BatteryState()
    bat.header.frame_id = FRAME
    bat.header.stamp = stamp
    for name in ('voltage', 'temperature', 'current', 'charge', 'capacity', 'design_capacity'):
        setattr(bat, name, math.nan)
    bat.percentage = float(energy) / capacity
    bat.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_DISCHARGING
    bat.power_supply_health = (BatteryState.POWER_SUPPLY_HEALTH_GOOD if energy > 0 else
                               BatteryState.POWER_SUPPLY_HEALTH_DEAD)
    bat.present = True
    bat.location = f'uav{k}'
    return bat


class Display:
    """Publishes the display messages of a slot on the topics that have a subscriber.

    ``poses`` and ``batteries`` are the U per-UAV publishers, ``markers`` the MarkerArray one
    (anything with ``publish`` and ``get_subscription_count``); ``show_markers`` switches the
    MarkerArray (the world's live ``markers`` parameter)."""

    def __init__(self, params: Params, poses: list, batteries: list, markers,
                 show_markers: bool = True):
        self.params = params
        self.poses, self.batteries, self.markers = poses, batteries, markers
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
        just flown or ``None``)."""
        s, e = self.params.scenario, self.params.energy
        for k, (pub_pose, pub_battery) in enumerate(zip(self.poses, self.batteries)):
            if pub_pose.get_subscription_count() > 0:
                pub_pose.publish(pose_message(stamp, uav_xy[k], s.altitude, heading[k]))
            if pub_battery.get_subscription_count() > 0:
                pub_battery.publish(battery_message(stamp, k, uav_battery[k], e.uav_battery_max))
        if self.builder is not None and self.markers.get_subscription_count() > 0:
            self.markers.publish(self.builder.build(stamp, uav_xy, device_xy, device_battery, hoe,
                                                    wet))
