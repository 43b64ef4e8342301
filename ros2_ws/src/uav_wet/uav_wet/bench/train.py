"""``uav-wet bench train``: the MAGRL update's rate, batched over UAVs against a per-agent loop
over the same networks."""
from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from uav_wet.marl.magrl import Magrl
from uav_wet.marl.networks import hidden_sizes, ObsConfig


def bench_train(device: str = 'cpu', seconds: float = 3.0, n_uavs: int = 4, n_devices: int = 6,
                batch_size: int = 128, width: int = 256, depth: int = 4) -> dict[str, Any]:
    """Updates per second of the full MAGRL update, batched over agents vs a per-agent Python
    loop over the same networks, measured in the same run (for ``uav-wet bench train``).

    Both learners do identical work per update (U local network sets, the global critic, one
    backward, Adam and the soft updates) on the same random batch of the training scenario's
    shapes (4 UAVs, 6 devices, 400 m, paper network sizes by default).
    """
    from uav_wet.marl.buffer import ReplayBuffer
    from uav_wet.marl.settings import Args
    from uav_wet.params import Params

    params = Params().replace(scenario={'n_uavs': n_uavs, 'n_devices': n_devices,
                                        'area': [400.0, 400.0]})
    obs_cfg = ObsConfig.from_params(params)
    cfg = Args(width=width, depth=depth)
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(4 * batch_size, n_uavs, n_devices, seed=0)
    n = 4 * batch_size
    m = params.obs_dim
    obs = rng.uniform(0, 1, (n, n_uavs, m)).astype(np.float32) * 50
    z = rng.uniform(0, 1, (n, n_uavs, n_uavs)).astype(np.float32)
    buf.add(obs, rng.uniform(-1, 1, (n, n_uavs, 3)), rng.normal(0, 1, (n, n_uavs)), obs[::-1],
            z, z[::-1], np.zeros(n), np.zeros(n), rng.uniform(0, 400, (n, n_devices, 2)))
    batch = buf.sample(batch_size)

    def rate(batched: bool) -> float:
        torch.manual_seed(0)
        learner = Magrl(obs_cfg, cfg, params.scenario.max_speed, device, batched=batched)
        for _ in range(3):  # warm-up (allocator, kernels)
            learner.update(batch)
        sync()
        k, t0 = 0, time.perf_counter()
        while True:
            learner.update(batch)
            k += 1
            if k % 5 == 0:
                sync()
                if time.perf_counter() - t0 >= seconds:
                    break
        return k / (time.perf_counter() - t0)

    def sync() -> None:
        if torch.device(device).type == 'cuda':
            torch.cuda.synchronize()

    batched = rate(True)
    loop = rate(False)
    return {'benchmark': 'train', 'n_uavs': n_uavs, 'n_devices': n_devices,
            'batch_size': batch_size, 'hidden': list(hidden_sizes(width, depth)),
            'device': str(device), 'threads': torch.get_num_threads(),
            'batched_updates_per_s': round(batched, 2), 'loop_updates_per_s': round(loop, 2),
            'speedup': round(batched / loop, 3)}


def bench_train_cli(args: Any) -> dict[str, Any]:
    """``uav-wet bench train``: :func:`bench_train` with the bench command's ``--seconds``, on one
    torch thread (two threads on a loaded 2-core machine run the update ~25x slower)."""
    torch.set_num_threads(1)
    return bench_train(seconds=float(getattr(args, 'seconds', 3.0)))
