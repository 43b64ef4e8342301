"""``uav-wet bench choice``: the update rate of the device-choice actor's MAGRL learner."""
from __future__ import annotations

from typing import Any

import torch


def bench_choice(args: Any) -> dict[str, Any]:
    """``uav-wet bench choice``: updates per second of the choice actor's MAGRL update (the
    ``choice`` recipe's sizes, batch 128 with half of it demonstrations) for the scenario of
    ``--params``, with and without the global critic, on one torch thread."""
    import time

    from uav_wet.marl.imitation import collect_demonstrations
    from uav_wet.marl.learner import build_learner
    from uav_wet.marl.settings import args_with
    from uav_wet.params import load_params

    torch.set_num_threads(1)
    params = load_params(args.params)
    out: dict[str, Any] = {'benchmark': 'choice', 'params': str(args.params),
                           'n_uavs': params.scenario.n_uavs,
                           'n_devices': params.scenario.n_devices, 'threads': 1}
    for method in ('magrl', 'magrl-g'):
        lr = build_learner(args_with('choice', params=str(args.params), out='unused',
                                     method=method, demo_episodes=8, seed=args.seed),
                           params=params)
        collect_demonstrations(lr)
        lr.buffer = lr.demo_buffer  # any stored transitions will do for timing
        for _ in range(3):
            lr.agent.update(lr.sample())
        k, t0 = 0, time.perf_counter()
        while k < 3 or time.perf_counter() - t0 < args.seconds:
            lr.agent.update(lr.sample())
            k += 1
        out[f'{method}_updates_per_s'] = round(k / (time.perf_counter() - t0), 2)
        out['batch_size'] = lr.args.batch_size
    return out
