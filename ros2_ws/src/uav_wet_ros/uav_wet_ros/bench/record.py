"""``uav-wet bench record``: what recording every topic (``uav-wet up --bag``) costs the lockstep
system, and whether the recorder's memory stays flat.

The system of ``uav-wet bench ros`` (the training scenario, 4 agent processes with an untrained
actor of the shipped size, the controller) runs alternately without and with the recorder
(``pairs`` times each, A B A B ..., so that both see the same machine load), ``episodes``
episodes per run; slots/s are the world's own (its stats file). The cost is the median of the
pairs' costs (each pair ran back to back); each process's CPU per slot (episodes 2 to the last
but one, from the processes' own counters) says where it goes. Then one long run with the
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
from uav_wet_ros.bench.system import _bench_actor, _read_json, _run_system
from uav_wet_ros.system.supervisor import ros_env, System
from uav_wet_ros.system.up import commands, Config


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
    pairs, episodes = 5, 5  # alternated A B A B ...: this machine varies ~20 % run to run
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
        cpu: dict[str, list[dict]] = {'off': [], 'on': []}  # CPU ms per slot by process
        for i in range(pairs):
            for mode in ('off', 'on'):
                name = f'{mode}{i}'
                c = cfg(name, mode == 'on', episodes)
                by = _run_system(commands(c), env, tmp / f'logs-{name}',
                                 world_stats=Path(c.stats_dir) / 'world.json',
                                 marks=(1, episodes - 1))
                rates[mode].append(_read_json(Path(c.stats_dir) / 'world.json')['slots_per_s'])
                cpu[mode].append(by['cpu_ms_per_slot_by_process'])
        world, rss = _run(cfg('long', True, long_episodes), env, tmp, 'long', watch='recorder')
        bag = tmp / 'long.bag'
        size = sum(f.stat().st_size for f in bag.iterdir()) if bag.is_dir() else 0
    if len(rss) < 2:
        raise UserError("the benchmark could not sample the recorder's memory")
    first = next((mb for done, mb in rss if done >= max(1, long_episodes // 10)), rss[0][1])
    off, on = statistics.median(rates['off']), statistics.median(rates['on'])
    pair_costs = [round(100.0 * (1.0 - b / a), 1) for a, b in zip(rates['off'], rates['on'])]

    def median_cpu(runs: list[dict]) -> dict:
        return {k: round(statistics.median(r[k] for r in runs if r.get(k) is not None), 3)
                for k in runs[0] if any(r.get(k) is not None for r in runs)}
    return {
        'benchmark': 'record', 'params': params_file, 'mode': 'lockstep',
        'uav_processes': params.scenario.n_uavs, 'runs_per_setting': pairs,
        'episodes_per_run': episodes, 'slots_per_s_without_bag': rates['off'],
        'slots_per_s_with_bag': rates['on'], 'median_without': round(off, 1),
        'median_with': round(on, 1),
        # each pair ran back to back: its cost is the least touched by this machine's slow and
        # fast phases (up to 1.8x between runs minutes apart), the median of the pairs' the figure
        'cost_pct_by_pair': pair_costs, 'cost_pct': round(statistics.median(pair_costs), 1),
        'cost_pct_of_medians': round(100.0 * (1.0 - on / off), 1),
        # the same as time: what recording adds to a slot (less tied to how fast the rest is)
        'added_ms_per_slot': round(1000.0 / on - 1000.0 / off, 2),
        # where it goes: each process's CPU per slot (median of the runs), episodes 2-4
        'cpu_ms_per_slot_by_process_without_bag': median_cpu(cpu['off']),
        'cpu_ms_per_slot_by_process_with_bag': median_cpu(cpu['on']),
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


def _watch(port: int, stop, topics=('/view/state', '/view/scene')) -> None:
    """A Foxglove WebSocket client subscribed to ``topics`` until ``stop`` is set (what a
    browser page or Foxglove costs the view)."""
    import websocket

    end = time.monotonic() + 60
    while not stop.is_set():
        try:
            ws = websocket.create_connection(f'ws://127.0.0.1:{port}', timeout=1,
                                             subprotocols=['foxglove.sdk.v1'])
            break
        except OSError:
            if time.monotonic() > end:
                return
            time.sleep(0.1)
    else:
        return
    subscribed = False
    try:
        while not stop.is_set():
            try:
                opcode, data = ws.recv_data()
            except websocket.WebSocketTimeoutException:
                continue
            if opcode == websocket.ABNF.OPCODE_TEXT and not subscribed:
                msg = json.loads(data)
                if msg.get('op') == 'advertise':
                    ids = [c['id'] for c in msg['channels'] if c['topic'] in topics]
                    ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                        {'id': i, 'channelId': c} for i, c in enumerate(ids)]}))
                    subscribed = True
    except (OSError, websocket.WebSocketException):
        return  # the view went away with the system
    finally:
        ws.close()


def bench_view(args: argparse.Namespace | None = None) -> dict:
    """``uav-wet bench view``: lockstep slots/s without the live view, with it (no client) and
    with a WebSocket client on its scene and state, alternated (3 runs each, 4 episodes), and
    the viz process's CPU per slot."""
    import socket
    import threading

    from uav_wet.params import load_params

    def free_port() -> int:
        with socket.socket() as s:
            s.bind(('127.0.0.1', 0))
            return s.getsockname()[1]

    params_file = str(Path(getattr(args, 'params', None) or REPO / 'params' /
                           'paper_train.yaml').resolve())
    params = load_params(params_file)
    env = ros_env(os.getpid() % 100 + 1 if 'ROS_DOMAIN_ID' not in os.environ else None)
    rates: dict[str, list[float]] = {'none': [], 'view': [], 'client': []}
    viz_cpu: dict[str, list[float | None]] = {'view': [], 'client': []}
    with tempfile.TemporaryDirectory(prefix='uav-wet-bench-view-') as tmp:
        tmp = Path(tmp)
        policy = _bench_actor(params, tmp / 'actor')
        for _ in range(3):
            for mode in rates:
                port = free_port()
                cfg = Config(params_file=params_file, policy=policy, exit_after_episode=True,
                             episodes=4, experience=str(tmp / 'x.uwx'),
                             stats_dir=str(tmp / 's'), view=mode != 'none', view_port=port,
                             page_port=free_port())
                stop = threading.Event()
                client = threading.Thread(target=_watch, args=(port, stop), daemon=True)
                if mode == 'client':
                    client.start()
                try:
                    cpu = _run_system(commands(cfg), env, tmp / 'logs',
                                      world_stats=tmp / 's' / 'world.json')
                finally:
                    stop.set()
                rates[mode].append(round(_read_json(tmp / 's' / 'world.json')['slots_per_s'], 1))
                if mode != 'none':
                    viz_cpu[mode].append(cpu['cpu_ms_per_slot_by_process'].get('viz'))
    med = {k: statistics.median(v) for k, v in rates.items()}
    return {'benchmark': 'view', 'params': params_file, 'mode': 'lockstep',
            'uav_processes': params.scenario.n_uavs, 'slots_per_s': rates,
            'median_slots_per_s': med, 'viz_cpu_ms_per_slot': viz_cpu,
            'cost_pct_no_client': round(100.0 * (1.0 - med['view'] / med['none']), 1),
            'cost_pct_with_client': round(100.0 * (1.0 - med['client'] / med['none']), 1),
            'machine_cpus': os.cpu_count()}
