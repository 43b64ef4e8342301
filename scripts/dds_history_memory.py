"""What a transient-local keep-last history costs a Fast DDS writer over time, with and without a
lifespan: the measurement behind ``uav_wet_ros.wire.topics.OUTAGE_SLOTS`` (the world's outage cover
is a depth, not a lifespan).

One process writes the same serialized Float64MultiArray on 3 topics at ``--rate`` samples/s per
topic (reliable, transient-local, keep-last ``--depth``, lifespan ``--lifespan`` s, 0 = none),
another reads them (the controller's QoS), both with this package's DDS settings (loopback
profile); the writer prints its heap in use (glibc ``mallinfo2``) every ``--every`` s as JSON.

    .venv/bin/python scripts/dds_history_memory.py --rate 3160 --lifespan 3 --depth 65536
    .venv/bin/python scripts/dds_history_memory.py --rate 3160 --lifespan 0 --depth 9000
"""
from __future__ import annotations

import argparse
import ctypes
import json
import os
import subprocess
import sys
import time

TOPICS = [f'/dds_history_memory{i}' for i in range(3)]


def qos(depth: int, lifespan: float):
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    q = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
    if lifespan > 0:
        q.lifespan = Duration(seconds=lifespan)
    return q


def heap_in_use_kib() -> int:
    class MallInfo2(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in (
            'arena', 'ordblks', 'smblks', 'hblks', 'hblkhd', 'usmblks', 'fsmblks', 'uordblks',
            'fordblks', 'keepcost')]
    libc = ctypes.CDLL('libc.so.6')
    libc.mallinfo2.restype = MallInfo2
    return libc.mallinfo2().uordblks >> 10


def reader(depth: int) -> None:
    import rclpy
    from std_msgs.msg import Float64MultiArray
    rclpy.init()
    node = rclpy.create_node('dds_history_memory_reader')
    subs = [node.create_subscription(Float64MultiArray, t, lambda _m: None, qos(depth, 0),
                                     raw=True) for t in TOPICS]
    try:
        rclpy.spin(node)
    except BaseException:  # noqa: BLE001 (stopped by the writer)
        pass
    del subs


def writer(a: argparse.Namespace) -> None:
    import numpy as np
    import rclpy
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray
    rclpy.init()
    node = rclpy.create_node('dds_history_memory_writer')
    pubs = [node.create_publisher(Float64MultiArray, t, qos(a.depth, a.lifespan)) for t in TOPICS]
    data = serialize_message(Float64MultiArray(data=np.arange(a.size, dtype=float).tolist()))
    time.sleep(2.0)  # discovery
    t0, n, report = time.monotonic(), 0, a.every
    while (elapsed := time.monotonic() - t0) < a.seconds:
        while n < int(elapsed * a.rate):
            for p in pubs:
                p.publish(data)
            n += 1
        if elapsed >= report:
            print(json.dumps({'s': round(elapsed, 1), 'samples_per_topic': n,
                              'heap_in_use_mib': round(heap_in_use_kib() / 1024, 1)}),
                  flush=True)
            report += a.every
        time.sleep(0.001)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--rate', type=float, default=3160.0, help='samples/s per topic')
    ap.add_argument('--lifespan', type=float, default=3.0, help='s; 0: none')
    ap.add_argument('--depth', type=int, default=65536)
    ap.add_argument('--seconds', type=float, default=24.0)
    ap.add_argument('--size', type=int, default=40, help='doubles per message')
    ap.add_argument('--every', type=float, default=2.0)
    ap.add_argument('--reader', action='store_true', help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.reader:
        return reader(a.depth)
    from uav_wet_ros.wire.dds import dds_environment
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))
    env.update(dds_environment(env))
    os.environ.update(env)
    sub = subprocess.Popen([sys.executable, __file__, '--reader', '--depth', str(a.depth)],
                           env=env)
    try:
        writer(a)
    finally:
        sub.terminate()
        sub.wait(10)


if __name__ == '__main__':
    main()
