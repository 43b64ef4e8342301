"""``uav-wet replay``: the float64 reference roll-out (:func:`uav_wet.sim.replay.replay`) of an
initial condition and actions given as .npz files, checked against the parameter file."""
from __future__ import annotations

import argparse
import zipfile

import numpy as np

from uav_wet.errors import UserError
from uav_wet.params import load_params
from uav_wet.sim.model import InitialCondition
from uav_wet.sim.replay import replay, save_npz_atomic

HELP = 'Roll the system model out with given initial condition and actions (float64).'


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
