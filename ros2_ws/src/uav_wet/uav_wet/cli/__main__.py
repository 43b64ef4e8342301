"""``python -m uav_wet.cli``: the same as the ``uav-wet`` command."""
import sys

from uav_wet.cli import main

sys.exit(main())
