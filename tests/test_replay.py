"""`uav-wet replay` writes OUT.npz (docs/interfaces.md) deterministically from the shared model."""
from pathlib import Path
import subprocess
import sys

import numpy as np

from uav_wet.params import load_params
from uav_wet.sim import initial_condition

ROOT = Path(__file__).resolve().parents[1]


def test_replay_cli_writes_contract_arrays(tmp_path):
    params = load_params(ROOT / 'params/paper_test.yaml')
    ic = initial_condition(params, 4)
    np.savez(tmp_path / 'init.npz', uav_xy=ic.uav_xy, device_xy=ic.device_xy,
             device_battery=ic.device_battery)
    rng = np.random.default_rng(0)
    act = np.stack([rng.uniform(0, 20, (100, 2)), rng.uniform(-np.pi, np.pi, (100, 2)),
                    rng.uniform(-1, 1, (100, 2))], axis=-1)
    np.savez(tmp_path / 'act.npz', action=act)
    outs = []
    for k in range(2):
        out = tmp_path / f'out{k}.npz'
        subprocess.run([sys.executable, '-m', 'uav_wet.cli', 'replay', '--params',
                        str(ROOT / 'params/paper_test.yaml'), '--init', str(tmp_path / 'init.npz'),
                        '--actions', str(tmp_path / 'act.npz'), '--out', str(out)], check=True)
        outs.append(dict(np.load(out)))
    o = outs[0]
    shapes = {'uav_xy': (101, 2, 2), 'uav_battery': (101, 2), 'device_battery': (101, 3),
              'harvested': (100, 3), 'hoe': (101, 3), 'wet': (100, 2), 'reward': (100, 2),
              'penalty': (100, 2), 'h_total': (), 'satisfied': (3,)}
    assert {k: v.shape for k, v in o.items()} == shapes
    assert o['uav_battery'].dtype == np.float64 and o['satisfied'].dtype == bool
    np.testing.assert_array_equal(o['wet'], (act[..., 2] >= 0).astype(int))
    np.testing.assert_array_equal(o['uav_xy'][0], ic.uav_xy)
    assert (o['uav_battery'][0] == 140000).all()
    for k in shapes:
        np.testing.assert_array_equal(outs[0][k], outs[1][k])
