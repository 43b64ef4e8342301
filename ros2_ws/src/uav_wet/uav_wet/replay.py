"""``uav-wet replay``: deterministic float64 roll-out of the system model with given actions.

The reference path: it steps the same :class:`~uav_wet.sim.model.Model` as the batched simulator,
with one environment, in float64. File formats are those of docs/interfaces.md.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import zipfile

import numpy as np

from uav_wet.errors import UserError
from uav_wet.fileio import atomic_write
from uav_wet.params import load_params, Params
from uav_wet.sim.model import InitialCondition, Model

HELP = 'Roll the system model out with given initial condition and actions (float64).'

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
    """Roll out ``actions`` (T, U, 3) from ``init`` (unbatched); returns the OUT arrays."""
    model = Model(params, np.float64)
    state = model.initial_state(InitialCondition(*(np.asarray(a)[None] for a in init)))
    rec = Recorder(model, state)
    for a in np.asarray(actions, dtype=np.float64):
        state, res = model.step(state, a[None])
        rec.add(state, res)
    return rec.result()


def _load_npz(path: str, what: str, keys: dict[str, tuple[int, ...]]) -> dict[str, np.ndarray]:
    """Read ``keys`` from an .npz and check shapes (from the parameter file) and finiteness."""
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except FileNotFoundError:
        raise UserError(f'{what} file {path!r} does not exist') from None
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise UserError(f'{what} file {path!r} is not a readable .npz ({exc})') from None
    out = {}
    for k, shape in keys.items():
        if k not in data:
            raise UserError(f'{what} file {path!r} has no array {k!r}; it needs '
                            f'{", ".join(keys)}')
        a = data[k]
        if a.shape != shape:
            raise UserError(f'{what} array {k!r} has shape {a.shape}, but the parameter file '
                            f'needs {shape}')
        if not np.issubdtype(a.dtype, np.number) or not np.isfinite(a).all():
            raise UserError(f'{what} array {k!r} must hold finite numbers')
        out[k] = a.astype(np.float64)
    return out


def save_npz_atomic(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """Write an .npz so that readers never see a partial file (temp file + rename)."""
    def write(tmp: str) -> None:
        with open(tmp, 'wb') as f:  # a file object: np.savez would append .npz to a name
            np.savez(f, **arrays)
    atomic_write(path, write, 0o644)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--params', required=True, help='scenario parameter file (YAML)')
    p.add_argument('--init', required=True, help='INIT.npz: uav_xy (U,2), device_xy (I,2), '
                   'device_battery (I,)')
    p.add_argument('--actions', required=True, help='ACTIONS.npz: action (T,U,3)')
    p.add_argument('--out', required=True, help='OUT.npz to write')


def run(args: argparse.Namespace) -> int:
    params = load_params(args.params)
    s = params.scenario
    u, i, t = s.n_uavs, s.n_devices, s.n_slots
    init = _load_npz(args.init, 'INIT', {'uav_xy': (u, 2), 'device_xy': (i, 2),
                                         'device_battery': (i,)})
    w, l_ = s.area
    xy = init['uav_xy']
    if (xy < 0).any() or (xy[:, 0] > w).any() or (xy[:, 1] > l_).any():
        raise UserError(f"INIT array 'uav_xy' has a UAV outside the area [0, {w}] x [0, {l_}] m")
    b_max = params.energy.device_battery_max
    b = init['device_battery']
    if (b < 0).any() or (b > b_max).any():
        raise UserError(f"INIT array 'device_battery' must lie in [0, {b_max}] mW*s "
                        '(energy.device_battery_max)')
    actions = _load_npz(args.actions, 'ACTIONS', {'action': (t, u, 3)})['action']
    out = replay(params, InitialCondition(init['uav_xy'], init['device_xy'],
                                          init['device_battery']), actions)
    save_npz_atomic(args.out, out)
    return 0
