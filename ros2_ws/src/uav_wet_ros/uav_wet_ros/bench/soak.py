"""``uav-wet bench soak``: ``uav-wet up`` in lockstep for ``--minutes``
(default 30) on the training scenario, an untrained actor per UAV and the recording controller
with experience rotation and retention; every process's resident memory once a minute and the
experience files' total size. Targets: every RSS within +5 % of its value after the first
minute; the storage within (``experience_keep`` + 1) segments."""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import tempfile
import time

from uav_wet.errors import UserError
from uav_wet.paths import REPO
from uav_wet.records.experience import segments
from uav_wet_ros.bench.record import rss_mb
from uav_wet_ros.bench.system import _bench_actor, _read_json
from uav_wet_ros.system.supervisor import ros_env, System
from uav_wet_ros.system.up import commands, Config

SEGMENT_MB, KEEP = 8, 2


def bench_soak(args: argparse.Namespace | None = None) -> dict:
    from uav_wet.params import load_params

    params_file = str(Path(getattr(args, 'params', None)
                           or REPO / 'params' / 'paper_train.yaml').resolve())
    minutes = float(getattr(args, 'minutes', 30.0) or 30.0)
    if minutes < 2:
        raise UserError(f'--minutes {minutes}: the soak needs at least 2 (one to settle)')
    params = load_params(params_file)
    env = ros_env(os.getpid() % 100 + 1 if 'ROS_DOMAIN_ID' not in os.environ else None)
    with tempfile.TemporaryDirectory(prefix='uav-wet-bench-soak-') as tmp:
        tmp = Path(tmp)
        xp = tmp / 'experience.uwx'
        cfg = Config(params_file=params_file, policy=_bench_actor(params, tmp / 'actor'),
                     seed=int(getattr(args, 'seed', 0) or 0), experience=str(xp),
                     stats_dir=str(tmp / 'stats'),
                     controller_params=[f'experience_segment_mb:={SEGMENT_MB}',
                                        f'experience_keep:={KEEP}'])
        system = System(commands(cfg), env, tmp / 'logs')
        samples: list[dict] = []
        start = time.monotonic()
        try:
            for minute in range(1, int(minutes) + 1):
                while time.monotonic() < start + 60.0 * minute:
                    if any(p.poll() is not None for p in system.procs.values()):
                        raise UserError(f'a node of the soak stopped; logs in {tmp / "logs"}')
                    time.sleep(0.5)
                files = [*segments(xp), xp]
                samples.append({
                    'minute': minute,
                    'rss_mb': {k: round(rss_mb(p.pid) or 0.0, 1)
                               for k, p in system.procs.items()},
                    'experience_bytes': sum(f.stat().st_size for f in files if f.exists()),
                    'experience_files': len(files),
                    'episodes': _read_json(tmp / 'stats' / 'world.json').get('episodes_done')})
        finally:
            system.stop()
    first, last = samples[0], samples[-1]
    growth = {k: round(100.0 * (last['rss_mb'][k] / v - 1.0), 1)
              for k, v in first['rss_mb'].items() if v}
    bound = (KEEP + 1) * SEGMENT_MB * 2**20
    return {
        'benchmark': 'soak', 'params': params_file, 'mode': 'lockstep', 'minutes': minutes,
        'uav_processes': params.scenario.n_uavs, 'episodes': last['episodes'],
        'slots': (last['episodes'] or 0) * params.scenario.n_slots,
        'experience_segment_mb': SEGMENT_MB, 'experience_keep': KEEP,
        'samples': samples, 'rss_growth_pct_after_minute_1': growth,
        'max_rss_growth_pct': max(growth.values()),
        'experience_bytes_max': max(s['experience_bytes'] for s in samples),
        'experience_bytes_bound': bound, 'machine_cpus': os.cpu_count(),
        'targets': {'rss_growth_pct': 5.0, 'experience_bytes': bound},
    }
