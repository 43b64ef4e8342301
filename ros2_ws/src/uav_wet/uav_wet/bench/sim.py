"""``uav-wet bench sim``: env-steps/s of the batched simulator."""
from __future__ import annotations

import argparse
import time

import numpy as np

from uav_wet.bench import machine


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
