"""``uav-wet bench <target> [--json]``: speed benchmarks that print their figures (run by hand).

Targets are registered in :data:`TARGETS` as ``'module:function'``; each function takes the parsed
arguments and returns a JSON-serialisable dict.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import signal
import time

import numpy as np

from uav_wet.errors import UserError
from uav_wet.paths import REPO

HELP = 'Speed benchmarks (prints figures; JSON with --json).'

TARGETS = {
    'sim': 'uav_wet.bench:bench_sim',
    'train': 'uav_wet.marl.magrl:bench_train_cli',
    'choice': 'uav_wet.marl.choice_bench:bench_choice_cli',
    'ros': 'uav_wet_ros.ros_bench:bench_ros',
    'distributed': 'uav_wet_ros.ros_bench:bench_distributed',
    'floor': 'uav_wet_ros.floor_bench:bench_floor',
    'record': 'uav_wet_ros.record_bench:bench_record',
    'view': 'uav_wet_ros.record_bench:bench_view',
    'soak': 'uav_wet_ros.soak_bench:bench_soak',
    'sweep': 'uav_wet.sweep_bench:bench_sweep',
}



def machine() -> dict:
    """What the figures were measured on."""
    return {'platform': platform.platform(), 'processor': platform.processor() or
            platform.machine(), 'cpus': os.cpu_count(), 'python': platform.python_version(),
            'numpy': np.__version__}


def _random_actions(rng: np.random.Generator, n: int, u: int, vmax: float, k: int = 8):
    """A pool of ``k`` random action arrays (n, U, 3), float32, cycled during timing."""
    a = rng.uniform(-1.0, 1.0, (k, n, u, 3)).astype(np.float32)
    a[..., 0] = (a[..., 0] + 1.0) * (vmax / 2)
    a[..., 1] *= np.pi
    return a


def _timed(step, min_seconds: float) -> tuple[int, float]:
    """Call ``step(i)`` repeatedly for at least ``min_seconds``; returns (calls, seconds)."""
    step(0)  # warm-up
    t0 = time.perf_counter()
    i = 0
    while True:
        step(i)
        i += 1
        dt = time.perf_counter() - t0
        if dt >= min_seconds:
            return i, dt


def bench_sim(args: argparse.Namespace) -> dict:
    """Env-steps/s of VecEnv for several n_envs on the training scenario, and of a loop that steps
    environments one at a time through the same equations (VecEnv with n_envs = 1, and the bare
    ``Model.step``); the speed-up is quoted against the faster of the two loops."""
    from uav_wet.params import load_params
    from uav_wet.sim.model import Model
    from uav_wet.sim.vec_env import VecEnv

    params = load_params(args.params)
    s = params.scenario
    rng = np.random.default_rng(args.seed)
    out: dict = {'benchmark': 'sim', 'params': str(args.params), 'dtype': 'float32',
                 'seed': args.seed, 'min_seconds': args.seconds, 'machine': machine(),
                 'vec_env': {}}
    for n in args.n_envs:
        env = VecEnv(params, n_envs=n, seed=args.seed)
        env.reset()
        acts = _random_actions(rng, n, s.n_uavs, s.max_speed)
        calls, dt = _timed(lambda i, env=env, acts=acts: env.step(acts[i % len(acts)]),
                           args.seconds)
        out['vec_env'][str(n)] = {'env_steps_per_s': n * calls / dt,
                                  'ms_per_step': 1e3 * dt / calls}

    k = args.loop_envs
    envs = [VecEnv(params, n_envs=1, seed=args.seed + j) for j in range(k)]
    for e in envs:
        e.reset()
    acts = _random_actions(rng, 1, s.n_uavs, s.max_speed)

    def loop_vecenv(i: int) -> None:
        for e in envs:
            e.step(acts[i % len(acts)])
    calls, dt = _timed(loop_vecenv, args.seconds)
    loop_vec = k * calls / dt

    model = Model(params, np.float32)
    states = [e.state for e in envs]

    def loop_model(i: int) -> None:
        for j in range(k):
            states[j] = model.step(states[j], acts[i % len(acts)])[0]
    calls, dt = _timed(loop_model, args.seconds)
    loop_bare = k * calls / dt
    best_loop = max(loop_vec, loop_bare)
    out['loop'] = {'envs': k, 'vecenv_n1_env_steps_per_s': loop_vec,
                   'model_step_env_steps_per_s': loop_bare}
    out['speedup_vs_loop'] = {n: v['env_steps_per_s'] / best_loop
                              for n, v in out['vec_env'].items()}
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('target', choices=sorted(TARGETS), help='what to measure')
    p.add_argument('--json', action='store_true', help='print the figures as JSON only')
    p.add_argument('--params', default=str(REPO / 'params' / 'paper_train.yaml'),
                   help='scenario (default: the training scenario)')
    p.add_argument('--seed', type=int, default=0, help='seed of the initial conditions/actions')
    p.add_argument('--seconds', type=float, default=2.0, help='minimum timing per figure')
    p.add_argument('--n-envs', type=int, nargs='+', default=[1, 64, 1024, 4096],
                   help='batch sizes of the sim benchmark')
    p.add_argument('--loop-envs', type=int, default=16,
                   help='environments stepped one at a time in the loop baseline')
    p.add_argument('--episodes', type=int, default=96,
                   help='sweep: training episodes of each of the 4 trials')
    p.add_argument('--minutes', type=float, default=30.0,
                   help='soak: how long uav-wet up runs (default 30)')
    p.add_argument('--policy', default=None,
                   help='ros: the agents policy (a policy folder or baseline name; default an '
                        'untrained mlp actor of the paper size)')


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    if args.seconds <= 0:
        raise UserError(f'--seconds must be > 0, got {args.seconds}')
    if any(n < 1 for n in args.n_envs) or args.loop_envs < 1:
        raise UserError('--n-envs and --loop-envs must be >= 1')
    module, func = TARGETS[args.target].split(':')
    # SIGTERM as Ctrl-C, so that a bench that starts nodes stops them (its finally blocks)
    before = signal.signal(signal.SIGTERM, _interrupt)
    try:
        result = getattr(importlib.import_module(module), func)(args)
    finally:
        signal.signal(signal.SIGTERM, before)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for key, value in result.items():
            print(f'{key}: {value}')
    return 0
