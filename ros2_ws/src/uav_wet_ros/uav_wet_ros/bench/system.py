"""``uav-wet bench ros`` and ``uav-wet bench distributed``: the ROS 2 system timed as a user
starts it (``uav-wet up``), from the nodes' own statistics files."""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import tempfile
import time

from uav_wet.errors import UserError
from uav_wet.paths import REPO
from uav_wet_ros.system.supervisor import ros_env, System
from uav_wet_ros.system.up import commands, Config


def _bench_actor(params, folder: Path) -> str:
    """A policy folder for ``params``: an untrained actor of the shipped size (inference time
    does not depend on the weights' values)."""
    import torch

    from uav_wet.marl.export import save_policy
    from uav_wet.marl.networks import Actor, hidden_sizes, ObsConfig

    torch.manual_seed(0)
    obs = ObsConfig.from_params(params)
    actor = Actor(params.scenario.n_uavs, obs.dim, hidden_sizes(256, 4),
                  params.scenario.max_speed)
    save_policy(folder, actor, obs, {'params_digest': params.digest(), 'method': 'untrained'})
    return str(folder)


CPU_TICK_S = 1.0 / os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid: int) -> float | None:
    """CPU time (user + system) a process has used so far, from its own counters
    (/proc/<pid>/stat); None once it is gone."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) * CPU_TICK_S


def cpu_sample(system: System) -> dict[str, float | None]:
    return {name: cpu_seconds(p.pid) for name, p in system.procs.items()}


def cpu_per_slot(a: dict[str, float | None], b: dict[str, float | None],
                 slots: float) -> tuple[float | None, dict[str, float | None]]:
    """CPU milliseconds per slot between two samples, summed over the processes and by
    process (None where a process was not there for both)."""
    if slots <= 0:
        return None, {}
    by = {k: (None if a.get(k) is None or b.get(k) is None else
              round(1000.0 * (b[k] - a[k]) / slots, 3)) for k in a}
    known = [v for v in by.values() if v is not None]
    return (round(sum(known), 3) if len(known) == len(by) else None), by


def _run_system(cmds: dict[str, list[str]], env: dict[str, str], log_dir: Path,
                late: str | None = None, world_stats: Path | None = None,
                marks: tuple[int, int] = (1, 3)) -> dict:
    """Run until the world exits; ``late`` names an agent started only once every other agent
    has logged that it is ready (a node joining a running system). With ``world_stats`` (the
    world's stats file, rewritten after each episode) every process's CPU time is sampled when
    the world has finished ``marks[0]`` and ``marks[1]`` episodes: the result holds the CPU ms
    per slot in between (the start-up and the last episode's teardown left out)."""
    first = {k: v for k, v in cmds.items() if k != late}
    system = System(first, env, log_dir)
    samples: dict[int, tuple[int, dict[str, float | None]]] = {}
    try:
        if late is not None:
            deadline = time.monotonic() + 120
            while not all('ready' in (log_dir / f'{k}.log').read_text()
                          for k in first if k.startswith('uav')):
                if time.monotonic() > deadline or system.procs['world'].poll() is not None:
                    raise UserError('the benchmark agents did not start')
                time.sleep(0.1)
            system.start(late, cmds[late], env, log_dir)
        while world_stats is not None and system.procs['world'].poll() is None \
                and len(samples) < len(marks):
            st = _read_json(world_stats)
            done = st.get('episodes_done', 0)
            if done in marks and done not in samples:
                samples[done] = (st['slots_timed'], cpu_sample(system))
            time.sleep(0.01)
        code = system.wait()
    finally:
        system.stop()
    if code != 0:
        log = (log_dir / 'world.log').read_text()[-2000:]
        raise UserError(f'the benchmark system failed (status {code}); world log:\n{log}')
    if world_stats is None:
        return {}
    if len(samples) < len(marks):
        raise UserError("the benchmark could not sample the processes' CPU time (the world "
                        'ended its episodes too fast)')
    (s0, a), (s1, b) = samples[marks[0]], samples[marks[1]]
    total, by = cpu_per_slot(a, b, s1 - s0)
    return {'cpu_ms_per_slot': total, 'cpu_ms_per_slot_by_process': by, 'cpu_slots': s1 - s0}


def bench_ros(args: argparse.Namespace | None = None) -> dict:
    """Lockstep over ROS 2 on the training scenario (U = 4 agent processes, a controller):
    slots/s, p50/p99 slot time, actor inference per decision, process start to first command
    (all processes started at once on this machine's cores, and one agent joining a running
    system); and the same actor stepped in-process (``uav_wet.act.evaluate``, one episode)."""
    import numpy as np

    from uav_wet.act.evaluate import evaluate, resolve_policy
    from uav_wet.params import load_params

    params_file = getattr(args, 'params', None) or str(REPO / 'params' / 'paper_train.yaml')
    seed = int(getattr(args, 'seed', 0) or 0)
    episodes = 4  # CPU sampled from the end of the first to the end of the third
    params = load_params(params_file)
    u = params.scenario.n_uavs
    requested = getattr(args, 'policy', None)
    env = ros_env(os.getpid() % 100 + 1 if 'ROS_DOMAIN_ID' not in os.environ else None)
    with tempfile.TemporaryDirectory(prefix='uav-wet-bench-ros-') as tmp:
        tmp = Path(tmp)
        policy = requested or _bench_actor(params, tmp / 'actor')
        if Path(policy).exists():
            policy = str(Path(policy).resolve())
        # loaded once, before any process starts (a clear error for an unusable policy), and
        # stepped in-process after the system runs
        actor = resolve_policy(policy, params, seed)

        def config(name: str, n_episodes: int) -> dict[str, list[str]]:
            return commands(Config(params_file=params_file, policy=policy, seed=seed,
                                   exit_after_episode=True, episodes=n_episodes,
                                   experience=str(tmp / f'{name}.uwx'),
                                   stats_dir=str(tmp / name)))

        cpu = _run_system(config('all', episodes), env, tmp / 'logs-all',
                          world_stats=tmp / 'all' / 'world.json')
        world = json.loads((tmp / 'all' / 'world.json').read_text())
        agents = [json.loads((tmp / 'all' / f'uav{k}.json').read_text()) for k in range(u)]
        _run_system(config('join', 1), env, tmp / 'logs-join', late=f'uav{u - 1}')
        joined = json.loads((tmp / 'join' / f'uav{u - 1}.json').read_text())

        t0 = time.perf_counter()
        evaluate(params, actor, 1, seed)
        in_process = params.scenario.n_slots / (time.perf_counter() - t0)

    def startup(a: dict) -> float:
        return a['first_command_wall'] - a['process_start_wall']

    return {
        'benchmark': 'ros', 'params': params_file, 'policy': requested
        or 'untrained mlp actor (4 x 256)', 'mode': 'lockstep', 'uav_processes': u,
        'episodes': episodes, 'slots': world['slots_timed'], 'slots_per_s': world['slots_per_s'],
        'slot_time_p50_ms': world['slot_time']['p50_ms'],
        'slot_time_p99_ms': world['slot_time']['p99_ms'],
        'slot_time_max_ms': world['slot_time']['max_ms'],
        'faults': {k: sum(v) for k, v in world['faults'].items()},
        'actor_decision_p50_ms': float(np.median([a['decision_time']['p50_ms'] for a in agents])),
        'actor_decision_p99_ms': float(max(a['decision_time']['p99_ms'] for a in agents)),
        'first_command_all_started_together_s': max(startup(a) for a in agents),
        'first_command_agent_joining_s': startup(joined),
        'in_process_slots_per_s': in_process,
        **cpu,  # cpu_ms_per_slot, cpu_ms_per_slot_by_process (/proc counters), cpu_slots
        'machine_cpus': os.cpu_count(),
        'targets': {'slots_per_s': 100, 'slot_time_p99_ms': 20, 'actor_decision_ms': 1,
                    'first_command_s': 3, 'cpu_ms_per_slot': 1.5},
    }


WARMUP_TRANSITIONS = 1500  # the learner's learning_starts (1000) and a margin


def learner_params(seed: int, updates_per_step: float = 1.0) -> list[str]:
    """The training controller of ``bench distributed`` (``--train-param`` items): 128 x 3,
    1/8 update per transition (updates_per_step over n_envs 8), no evaluations."""
    return ['width:=128', 'depth:=3', 'speed_map:=cartesian', 'learning_starts:=1000',
            'episodes:=1000000', 'eval_every:=0', f'seed:={seed}',
            f'updates_per_step:={updates_per_step}']


def bench_distributed(args: argparse.Namespace | None = None) -> dict:
    """``uav-wet bench distributed``: experience throughput (slots/s reaching the learner) and
    the learner's update rate of ``uav-wet up --train`` with N = 1, 2, 4 simulators, on the
    scenario ``--params`` (the bench default: the training scenario, 4 agents per simulator).

    Each N runs the whole system (N lockstep worlds, N x U exploring agent processes, one
    training controller with the shipped recipe's network sizes, 128 x 3) from a fresh run
    folder; once the learner has passed its warm-up (``learning_starts`` transitions) the rates
    are measured over ``--seconds`` (at least 10) from the controller's 1 Hz counters. The
    learner owes updates_per_step / n_envs = 1/8 update per transition (as ``uav-wet train``);
    ``owed_growth_per_s`` > 0 means it cannot keep up and collection runs ahead of it. The same
    three systems then run with the learner idle (``updates_per_step 0``: collection only), which
    shows what the simulators and agents alone can do on this machine's cores.

    ``--hosts N`` runs :func:`uav_wet_ros.bench.multihost.bench_hosts` instead.
    """
    from uav_wet.params import load_params

    params_file = str(Path(getattr(args, 'params', None) or REPO / 'params' / 'paper_train.yaml')
                      .resolve())
    seconds = max(float(getattr(args, 'seconds', 10.0) or 10.0), 10.0)
    params = load_params(params_file)
    env = ros_env(os.getpid() % 100 + 1 if 'ROS_DOMAIN_ID' not in os.environ else None)
    results = []
    for learner, n in [(True, 1), (True, 2), (True, 4), (False, 1), (False, 2), (False, 4)]:
        with tempfile.TemporaryDirectory(prefix='uav-wet-bench-dist-') as tmp:
            tmp = Path(tmp)
            cfg = Config(params_file=params_file, policy='', experience='', train=True, sims=n,
                         out=str(tmp / 'run'), stats_dir=str(tmp / 'stats'),
                         train_params=learner_params(int(getattr(args, 'seed', 0)),
                                                     1.0 if learner else 0.0),
                         controller_params=['checkpoint_every_s:=3600.0'])
            system = System(commands(cfg), env, tmp / 'logs')
            stats = tmp / 'stats' / 'controller.json'
            try:
                deadline = time.monotonic() + 180
                while True:
                    st = _read_json(stats)
                    if st.get('transitions', 0) >= WARMUP_TRANSITIONS:
                        break
                    if time.monotonic() > deadline or system.procs['controller'].poll() \
                            is not None:
                        raise UserError(f'the distributed system with {n} simulators did not '
                                        'start (logs: ' + str(tmp / 'logs') + ')')
                    time.sleep(0.5)
                x_a, cpu_a, wait_a = _fresh_sample(system, stats)
                time.sleep(seconds + 1.5)
                x_b, cpu_b, wait_b = _fresh_sample(system, stats)
                st = _read_json(stats)
            finally:
                system.stop()
        cpu_total, cpu_by = cpu_per_slot(cpu_a, cpu_b, x_b - x_a)
        samples = [s for s in st['samples'] if s[1] >= WARMUP_TRANSITIONS]
        (t0, x0, u0), (t1, x1, u1) = samples[0], samples[-1]
        dt = t1 - t0
        results.append({'learner': 'on' if learner else 'off (collection only)', 'sims': n,
                        'agent_processes': n * params.scenario.n_uavs,
                        'seconds': round(dt, 2), 'slots_per_s': round((x1 - x0) / dt, 1),
                        'updates_per_s': round((u1 - u0) / dt, 2),
                        'owed_growth_per_s': round(((x1 - x0) / 8 * learner - (u1 - u0)) / dt,
                                                   2),
                        'refused': st.get('refused'), 'stats_wait_s': max(wait_a, wait_b),
                        'cpu_ms_per_slot': cpu_total,
                        'cpu_ms_per_slot_by_process': cpu_by})
    for r in results:
        base = next(b['slots_per_s'] for b in results
                    if b['learner'] == r['learner'] and b['sims'] == 1)
        r['speedup_vs_1'] = round(r['slots_per_s'] / base, 3) if base else None
    return {'benchmark': 'distributed', 'params': params_file, 'mode': 'lockstep',
            'network': '128 x 3', 'updates_per_transition': 1 / 8, 'results': results,
            'machine_cpus': os.cpu_count(), 'targets': {'speedup_2_sims': 1.6}}


def _fresh_sample(system: System, stats: Path) -> tuple[int, dict[str, float | None], float]:
    """The controller's transition count the moment it rewrites its 1 Hz stats file, every
    process's CPU time at that moment, and how long that took (s). The 1 Hz timer waits behind
    the controller's messages and its learner thread: with 2 simulators of the test scenario
    (~600 slots/s) it came up to 4 s late, with 4 simulators of the training scenario up to 14 s
    (8 processes per core). A late file is a figure (``stats_wait_s``; the controller's
    ``/diagnostics`` beat shows the same lag as ``timer_lag_ms``), not a failure: only a
    controller that exited is one; after 120 s the sample is the file as it is."""
    before = _read_json(stats).get('transitions')
    start = time.monotonic()
    while time.monotonic() < start + 120:
        now = _read_json(stats).get('transitions')
        if now is not None and now != before:
            break
        if system.procs['controller'].poll() is not None:
            raise UserError('the training controller exited (status '
                            f'{system.procs["controller"].returncode})')
        time.sleep(0.005)
    return int(now or 0), cpu_sample(system), round(time.monotonic() - start, 2)


def _read_json(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {}
