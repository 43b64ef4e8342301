"""``uav-wet replay``: deterministic float64 roll-out of the system model with given actions.

The reference path: it steps the same :class:`~uav_wet.sim.model.Model` as the batched simulator,
with one environment, in float64. File formats are those of docs/interfaces.md.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from uav_wet.fileio import atomic_write
from uav_wet.params import Params
from uav_wet.sim.model import InitialCondition, Model

OUT_KEYS = ('uav_xy', 'uav_battery', 'device_battery', 'harvested', 'hoe', 'wet', 'reward',
            'penalty', 'h_total', 'satisfied')


class Recorder:
    """Collects one environment's trajectory slot by slot (OUT.npz, docs/interfaces.md).

    Shared by ``replay`` and the ROS 2 world node's ``record_path``.
    """

    def __init__(self, model: Model, state):
        self.model = model
        self.uav_xy = [state.uav_xy[0].copy()]
        self.uav_battery = [state.uav_battery[0].copy()]
        self.device_battery = [state.device_battery[0].copy()]
        self.hoe = [state.hoe[0].copy()]
        self.harvested, self.wet, self.reward, self.penalty = [], [], [], []

    def add(self, state, res) -> None:
        """Record the state after a slot and what the slot produced (environment 0)."""
        self.uav_xy.append(state.uav_xy[0].copy())
        self.uav_battery.append(state.uav_battery[0].copy())
        self.device_battery.append(state.device_battery[0].copy())
        self.hoe.append(state.hoe[0].copy())
        self.harvested.append(res.harvested[0].copy())
        self.wet.append(res.wet[0].copy())
        self.reward.append(res.reward[0].copy())
        self.penalty.append(res.penalty[0].copy())

    def result(self) -> dict[str, np.ndarray]:
        """The OUT arrays; ``h_total`` (eq. 8) counts only devices unsatisfied at the end."""
        thr = self.model.params.energy.device_threshold
        out = {k: np.asarray(getattr(self, k), dtype=np.float64) for k in OUT_KEYS[:-2]}
        out['wet'] = out['wet'].astype(np.int8)
        satisfied = out['device_battery'][-1] >= thr
        out['satisfied'] = satisfied
        out['h_total'] = np.float64(out['hoe'][1:, ~satisfied].sum())
        return out


def replay(params: Params, init: InitialCondition, actions: np.ndarray) -> dict[str, np.ndarray]:
    """Roll out ``actions`` (T, U, 3) from ``init`` (unbatched); returns the OUT arrays. The
    paper's static model only: an episode whose demand changes needs its seed, not its initial
    condition (``uav-wet evaluate`` reproduces it)."""
    from uav_wet.sim.dynamics import static_only
    static_only(params, 'a replay of an initial condition and actions')
    model = Model(params, np.float64)
    state = model.initial_state(InitialCondition(*(np.asarray(a)[None] for a in init)))
    rec = Recorder(model, state)
    for a in np.asarray(actions, dtype=np.float64):
        state, res = model.step(state, a[None])
        rec.add(state, res)
    return rec.result()


def save_npz_atomic(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """Write an .npz so that readers never see a partial file (temp file + rename)."""
    def write(tmp: str) -> None:
        with open(tmp, 'wb') as f:  # a file object: np.savez would append .npz to a name
            np.savez(f, **arrays)
    atomic_write(path, write, 0o644)


