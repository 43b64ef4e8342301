"""``uav-wet bench record``: what recording every topic (``uav-wet up --bag``) costs the lockstep
system, and whether the recorder's memory stays flat.

The system of ``uav-wet bench ros`` (the training scenario, 4 agent processes with an untrained
actor of the shipped size, the controller) runs alternately without and with the recorder
(``pairs`` times each, A B A B ..., so that both see the same machine load), ``episodes``
episodes per run; slots/s are the world's own (its stats file). Then one long run with the
recorder (``long_slots`` slots) samples the recorder's resident memory (/proc/<pid>/status)
after every episode.
"""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import statistics
import tempfile
import time

from uav_wet.errors import UserError
from uav_wet.paths import REPO
from uav_wet_ros.ros_bench import _bench_actor, _read_json
from uav_wet_ros.supervisor import ros_env, System
from uav_wet_ros.up import commands, Config


def rss_mb(pid: int) -> float | None:
    """Resident memory of a process in MiB (None once it is gone)."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _run(cfg: Config, env: dict, tmp: Path, name: str, watch: str | None = None
         ) -> tuple[dict, list[tuple[int, float]]]:
    """Run ``cfg`` until the world exits: the world's stats, and (with ``watch``) that
    process's RSS after each episode as (episodes done, MiB)."""
    system = System(commands(cfg), env, tmp / f'logs-{name}')
    stats = Path(cfg.stats_dir) / 'world.json'
    rss: list[tuple[int, float]] = []
    try:
        while system.procs['world'].poll() is None:
            if watch is not None:
                done = _read_json(stats).get('episodes_done', 0)
                if done and (not rss or rss[-1][0] != done):
                    mb = rss_mb(system.procs[watch].pid)
                    if mb is not None:
                        rss.append((done, mb))
            time.sleep(0.05)
        code = system.wait()
    finally:
        system.stop()
    if code != 0:
        raise UserError(f'the benchmark system failed (status {code}); logs in '
                        f'{tmp / f"logs-{name}"}')
    return json.loads(stats.read_text()), rss


def bench_record(args: argparse.Namespace | None = None) -> dict:
    from uav_wet.params import load_params

    params_file = getattr(args, 'params', None) or str(REPO / 'params' / 'paper_train.yaml')
    params_file = str(Path(params_file).resolve())
    seed = int(getattr(args, 'seed', 0) or 0)
    pairs, episodes = 3, 3
    long_slots = int(getattr(args, 'long_slots', 10_000) or 10_000)
    params = load_params(params_file)
    env = ros_env(os.getpid() % 100 + 1 if 'ROS_DOMAIN_ID' not in os.environ else None)
    t = params.scenario.n_slots
    long_episodes = max(2, -(-long_slots // t))
    with tempfile.TemporaryDirectory(prefix='uav-wet-bench-record-') as tmp:
        tmp = Path(tmp)
        policy = _bench_actor(params, tmp / 'actor')

        def cfg(name: str, bag: bool, n: int) -> Config:
            return Config(params_file=params_file, policy=policy, seed=seed,
                          exit_after_episode=True, episodes=n,
                          experience=str(tmp / f'{name}.uwx'), stats_dir=str(tmp / name),
                          bag=str(tmp / f'{name}.bag') if bag else '')

        rates: dict[str, list[float]] = {'off': [], 'on': []}
        for i in range(pairs):
            for mode in ('off', 'on'):
                world, _ = _run(cfg(f'{mode}{i}', mode == 'on', episodes), env, tmp,
                                f'{mode}{i}')
                rates[mode].append(world['slots_per_s'])
        world, rss = _run(cfg('long', True, long_episodes), env, tmp, 'long', watch='recorder')
        bag = tmp / 'long.bag'
        size = sum(f.stat().st_size for f in bag.iterdir()) if bag.is_dir() else 0
    if len(rss) < 2:
        raise UserError("the benchmark could not sample the recorder's memory")
    first = next((mb for done, mb in rss if done >= max(1, long_episodes // 10)), rss[0][1])
    off, on = statistics.median(rates['off']), statistics.median(rates['on'])
    return {
        'benchmark': 'record', 'params': params_file, 'mode': 'lockstep',
        'uav_processes': params.scenario.n_uavs, 'runs_per_setting': pairs,
        'episodes_per_run': episodes, 'slots_per_s_without_bag': rates['off'],
        'slots_per_s_with_bag': rates['on'], 'median_without': round(off, 1),
        'median_with': round(on, 1), 'cost_pct': round(100.0 * (1.0 - on / off), 1),
        'long_run_slots': long_episodes * t,
        'long_run_slots_per_s': world['slots_per_s'],
        'recorder_rss_mb': [[d, round(mb, 1)] for d, mb in rss],
        'recorder_rss_mb_after_10pct': round(first, 1),
        'recorder_rss_mb_end': round(rss[-1][1], 1),
        'recorder_rss_growth_pct': round(100.0 * (rss[-1][1] / first - 1.0), 1),
        'bag_bytes': size, 'bag_bytes_per_slot': round(size / (long_episodes * t), 1),
        'machine_cpus': os.cpu_count(),
        'targets': {'cost_pct': 10.0, 'recorder_rss': 'flat over 10,000 slots'},
    }
