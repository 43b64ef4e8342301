"""Where the repository's files are: the one definition of the repository root.

The core package lives in ``ros2_ws/src/uav_wet/uav_wet`` of a checkout (installed in editable
mode by ``make venv``), so the root is four folders up from this file. Files under it that the
tools read by default (``params/``, ``policies/``, ``recipes/``) are looked up here when a
relative path does not exist in the working directory.
"""
from pathlib import Path

REPO = Path(__file__).resolve().parents[4]

__all__ = ['REPO']
