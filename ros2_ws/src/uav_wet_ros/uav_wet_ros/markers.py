"""visualization_msgs/MarkerArray of one slot for RViz and Foxglove (frame ``world``, metres).

Namespaces: ``devices`` (cylinder per device, green once B_i >= B^thr, else yellow to red as its
HoE H_i grows to ``HOE_RED``), ``uavs`` (sphere per UAV at the flight altitude), ``charging``
(flat disc under each UAV whose WET was on in the slot just flown, radius = the one-UAV charging
radius, where the received power reaches P_sen).
"""
from __future__ import annotations

import numpy as np
from visualization_msgs.msg import Marker, MarkerArray

from uav_wet.params import Params
from uav_wet.sim.physics import charging_radius

HOE_RED = 10.0  # HoE shown fully red
SATISFIED = (0.1, 0.8, 0.2, 1.0)
UAV = (0.2, 0.4, 1.0, 1.0)
DISC = (0.2, 0.6, 1.0, 0.3)


def _marker(ns: str, k: int, kind: int, z: float, scale: tuple[float, float, float],
            rgba: tuple[float, float, float, float]) -> Marker:
    m = Marker()
    m.header.frame_id = 'world'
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

    def build(self, stamp, uav_xy: np.ndarray, device_xy: np.ndarray, device_battery: np.ndarray,
              hoe: np.ndarray, wet: np.ndarray | None) -> MarkerArray:
        """``uav_xy`` (U, 2), ``device_xy`` (I, 2), ``device_battery`` (I,), ``hoe`` (I,),
        ``wet`` (U,) of the last slot (``None`` before the first)."""
        thr = self.params.energy.device_threshold
        for i, m in enumerate(self.devices):
            m.header.stamp = stamp
            m.pose.position.x, m.pose.position.y = float(device_xy[i, 0]), float(device_xy[i, 1])
            if device_battery[i] >= thr:
                rgba = SATISFIED
            else:
                f = float(np.clip(hoe[i] / HOE_RED, 0.0, 1.0))
                rgba = (1.0, 0.9 * (1.0 - f), 0.0, 1.0)
            m.color.r, m.color.g, m.color.b, m.color.a = rgba
        for k, (uav, disc) in enumerate(zip(self.uavs, self.discs)):
            x, y = float(uav_xy[k, 0]), float(uav_xy[k, 1])
            for m in (uav, disc):
                m.header.stamp = stamp
                m.pose.position.x, m.pose.position.y = x, y
            on = wet is not None and wet[k] > 0 and self.radius > 0
            disc.action = Marker.ADD if on else Marker.DELETE
        return self.array
