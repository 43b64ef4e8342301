"""Speed benchmarks of the core (``uav-wet bench sim|train|choice|sweep``); each prints its
figures as JSON. The ROS 2 system's benchmarks are in :mod:`uav_wet_ros.bench`."""
from __future__ import annotations

import os
import platform

import numpy as np


def machine() -> dict:
    """What the figures were measured on (every benchmark reports it)."""
    return {'platform': platform.platform(), 'processor': platform.processor() or
            platform.machine(), 'cpus': os.cpu_count(), 'python': platform.python_version(),
            'numpy': np.__version__}
