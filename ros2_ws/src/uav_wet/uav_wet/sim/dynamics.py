"""Demand that changes (``dynamics.enabled``), a documented extension of the paper's model
(docs/model.md, "Demand that changes").

In the paper a device only gains energy, so every need is known at t = 0. With dynamics on,
device i of an episode consumes c_i mW*s in every slot, c_i ~ U[consumption_range] drawn once per
episode and never observed (the UAVs see only batteries and HoE), and in each slot, with
probability ``burst_probability``, a burst takes a further U[burst_energy] mW*s:

    B_i[t+1] = min(max(B_i[t] + E_i^har[t] - c_i - burst_i[t], 0), B_i^max)

so that a satisfied device falls below B^thr again. Each episode draws from its own generator,
seeded from the episode's seed (``uav-wet evaluate``'s S + k, the collector's draws), so an
episode's demand does not depend on which others run beside it.
"""
from __future__ import annotations

import numpy as np

from uav_wet.errors import UserError
from uav_wet.params import Params

_TAG = 0x64796E  # 'dyn': the demand's stream of an episode seed, apart from its initial draw


class Demand:
    """The hidden demand of ``n`` episodes: per-episode rates and per-slot bursts."""

    def __init__(self, params: Params, n: int):
        self.params = params
        self.rates = np.zeros((n, params.scenario.n_devices))
        self.rngs: list[np.random.Generator] = [np.random.default_rng(0) for _ in range(n)]

    def reset(self, seeds: list[int] | np.ndarray, mask: np.ndarray | None = None) -> None:
        """Draw the rates of the episodes where ``mask`` (all without one) from their seeds, one
        per episode reset."""
        idx = np.arange(len(self.rngs)) if mask is None else np.flatnonzero(mask)
        lo, hi = self.params.dynamics.consumption_range
        i = self.params.scenario.n_devices
        for k, seed in zip(idx, seeds):
            rng = np.random.default_rng(np.random.SeedSequence([int(seed), _TAG]))
            self.rngs[k] = rng
            self.rates[k] = rng.uniform(lo, hi, i)

    def drain(self) -> np.ndarray:
        """Every episode's consumption of this slot (n, I) mW*s: its rate plus any burst."""
        d = self.params.dynamics
        lo, hi = d.burst_energy
        out = self.rates.copy()
        for k, rng in enumerate(self.rngs):
            burst = rng.random(out.shape[1]) < d.burst_probability
            out[k] += np.where(burst, rng.uniform(lo, hi, out.shape[1]), 0.0)
        return out


def static_only(params: Params, what: str) -> None:
    """Refuse (one :class:`UserError` line) a scenario with dynamics in ``what``, a part that
    runs the paper's static model only: the ROS 2 world (whose records the controller checks
    against that model) and ``uav-wet replay``."""
    if params.dynamics.enabled:
        raise UserError(f"dynamics.enabled is true, but {what} runs the paper's static model "
                        'only; a scenario whose demand changes runs in uav-wet evaluate, report, '
                        'bound, train and bench decide (docs/model.md, "Demand that changes")')


__all__ = ['Demand', 'static_only']
