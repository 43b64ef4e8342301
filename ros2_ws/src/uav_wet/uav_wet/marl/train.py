"""``uav-wet train``: MAGRL (or one of its ablations) on a scenario, from top to bottom in
:func:`train`.

Collection runs ``n_envs`` environments of :class:`~uav_wet.sim.VecEnv` in lockstep: they start
together and end together at T, so one *iteration* is one episode of every environment. Each
vector step stores n_envs joint transitions (o, a, r, o', Z, Z', flags, device positions) and
makes ``updates_per_step`` MAGRL updates (Algorithm 1, lines 9-19; lines 1-8 per iteration).
Before the first iteration come, where the settings ask for them, the demonstrator's episodes
(``demo_episodes``) and the DAgger rounds (``dagger_iterations``) of
:mod:`uav_wet.marl.imitation`.

The run folder, resuming (``--resume`` continues a run exactly where its checkpoint left it,
random generators included), progress rows, evaluation, ``best/`` and ``policy/`` belong to
:class:`uav_wet.marl.run.TrainingRun`; this module is the VecEnv collector that feeds it.
"""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
import sys
from typing import Any

import numpy as np

from uav_wet.marl.settings import Args


def episode_stats(info: dict[str, Any], n_slots: int) -> list[dict[str, float]]:
    """Per-episode statistics of the environments that just finished (VecEnv's ``info``)."""
    slots = np.where(info['slots_to_all_satisfied'] >= 0, info['slots_to_all_satisfied'],
                     n_slots + 1)
    return [{'return': float(info['episode_return'][k]), 'h_total': float(info['h_total'][k]),
             'hoe_area': float(info['hoe_area'][k]),
             'all_satisfied': float(info['satisfied'][k].all()),
             'uav_battery_min': float(info['uav_battery'][k].min()),
             'collisions': float(info['collisions'][k]),
             'out_of_area': float(info['out_of_area'][k]), 'slots': float(slots[k])}
            for k in range(len(slots))]


def train(args: Args, command: str | None = None,
          on_row: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Train per ``args``; returns a summary (iterations, updates, time, evaluations, paths).
    ``on_row`` is called with each ``progress.csv`` row once it is written (``uav-wet sweep``
    reports them to Ray Tune)."""
    from tqdm import tqdm

    from uav_wet.marl.imitation import collect_demonstrations, Dagger, run_dagger
    from uav_wet.marl.run import TrainingRun
    from uav_wet.sim import VecEnv

    # -- set-up: the run (folder, learner, resume) and the collector's environments -------------
    run = TrainingRun(args, command, resume=args.resume)
    run.on_row = on_row
    lr = run.lr
    s = lr.params.scenario
    env = VecEnv(lr.env_params, args.n_envs, seed=lr.env_seed, auto_reset=False)
    dagger = Dagger(lr) if args.dagger_iterations > 0 else None

    def collector_state() -> dict[str, Any]:
        return {'env_rng': env.rng.bit_generator.state,
                **(dagger.state() if dagger is not None else {})}

    run.collector_state = collector_state
    if run.resumed:
        env.rng.bit_generator.state = run.extra['env_rng']
        if dagger is not None:
            dagger.load(run.extra)

    # -- learning from the demonstrator ---------------------------------------------------------
    if lr.demo_buffer is not None and len(lr.demo_buffer) == 0:
        collect_demonstrations(lr)
    if dagger is not None and not dagger.done:
        def show(fig: dict[str, Any], row: dict[str, Any], _: float) -> None:
            if args.progress:
                print(f'DAgger round {fig["round"]}/{args.dagger_iterations} '
                      f'({fig["devices"]} devices): {fig["states"]} states, loss '
                      f'{fig["loss"]:.3f}, accuracy {fig["accuracy"]:.3f}, eval all satisfied '
                      f'{row["eval_all_satisfied_rate"]:.2f}', file=sys.stderr, flush=True)
        run_dagger(run, dagger, show)

    # -- the loop: one iteration = one episode of every environment (Algorithm 1, line 2) ---------
    bar = tqdm(total=run.n_iter, initial=run.iteration, disable=not args.progress, unit='it',
               desc=f'{args.method} {Path(args.params).stem}', dynamic_ncols=True)
    shaping, potential = lr.shaping, lr.potential
    while run.iteration < run.n_iter and not run.finished and not run.time_up:
        obs = env.reset()  # line 3: fresh UAV / device positions and batteries
        z = env.similarity()  # line 4
        dev = env.device_xy.copy()  # constant within the episode
        phi = potential(obs, dev) if shaping else None  # Phi(s), carried to the next slot
        info: dict[str, Any] = {}
        for _ in range(s.n_slots):  # line 5
            t = env.state.t.copy()
            if not run.learning:
                action, a_norm, option = lr.uniform_action(obs, dev)
            else:
                action, a_norm, option = lr.agent.act(obs, dev, t)  # line 6
            next_obs, reward, terminated, truncated, info = env.step(action)  # line 7
            next_z = info['similarity']
            if shaping:
                phi_next = potential(next_obs, dev)
                reward = lr.shaped(reward, phi, phi_next)
                phi = phi_next
            run.add_step(obs, a_norm, reward, next_obs, z, next_z, terminated, truncated, dev,
                         option=option, t=t, shaped=True)  # line 8
            obs, z = next_obs, next_z
            run.learn()  # lines 9-19
        for row in run.end_episodes(episode_stats(info, s.n_slots)):
            post = {'R': f'{row["return"]:.2f}', 'H': f'{row["h_total"]:.0f}',
                    'sat': f'{row["all_satisfied"]:.2f}'}
            if run.last_eval is not None:
                post['eval_sat'] = f'{run.last_eval["all_satisfied_rate"]:.2f}'
            bar.set_postfix(post, refresh=False)
            bar.update(1)
    if not run.finished:  # stopped by the time limit during imitation, or nothing left to do
        run.write_policy(run.out / 'policy')
        run.checkpoint()
        run.stopped_by_time = run.time_up and run.iteration < run.n_iter
    bar.close()
    run.close()
    return run.summary()


__all__ = ['episode_stats', 'train']
