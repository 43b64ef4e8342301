"""``uav-wet replay`` from the command line: a good run, and bad input that must fail cleanly."""
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from uav_wet.params import load_params
from uav_wet.sim import initial_condition
from uav_wet.sim.replay import OUT_KEYS

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / 'params' / 'paper_test.yaml'
P = load_params(PARAMS)
T, U, N_DEV = P.scenario.n_slots, P.scenario.n_uavs, P.scenario.n_devices


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'uav_wet.cli', 'replay', *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def good_inputs() -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    ic = initial_condition(P, 0)
    init = {'uav_xy': ic.uav_xy, 'device_xy': ic.device_xy, 'device_battery': ic.device_battery}
    rng = np.random.default_rng(0)
    action = np.stack([rng.uniform(0, 20, (T, U)), rng.uniform(-np.pi, np.pi, (T, U)),
                       rng.uniform(-1, 1, (T, U))], axis=-1)
    return init, {'action': action}


def write(tmp_path: Path, init: dict, actions: dict) -> tuple[Path, Path]:
    np.savez(tmp_path / 'init.npz', **init)
    np.savez(tmp_path / 'actions.npz', **actions)
    return tmp_path / 'init.npz', tmp_path / 'actions.npz'


def test_good_run_writes_out(tmp_path):
    init, actions = good_inputs()
    i, a = write(tmp_path, init, actions)
    out = tmp_path / 'out.npz'
    r = cli('--params', str(PARAMS), '--init', str(i), '--actions', str(a), '--out', str(out))
    assert r.returncode == 0, r.stderr
    with np.load(out) as f:
        assert set(f.files) == set(OUT_KEYS)
        assert f['uav_xy'].shape == (T + 1, U, 2)
        np.testing.assert_array_equal(f['uav_xy'][0], init['uav_xy'])


def _bad(case: str) -> tuple[dict, dict]:
    init, actions = good_inputs()
    a = actions['action']
    if case == 'init_uav_xy_shape':
        init['uav_xy'] = np.zeros((U + 1, 2))
    elif case == 'init_device_battery_shape':
        init['device_battery'] = np.zeros((N_DEV, 1))
    elif case == 'init_missing_array':
        del init['device_xy']
    elif case == 'actions_too_few_slots':
        actions['action'] = a[:-1]
    elif case == 'actions_wrong_uavs':
        actions['action'] = np.concatenate([a, a[:, :1]], axis=1)
    elif case == 'actions_nan':
        a[5, 1, 0] = np.nan
    elif case == 'actions_inf':
        a[0, 0, 1] = np.inf
    else:
        raise AssertionError(case)
    return init, actions


WORDS = {'init_uav_xy_shape': 'uav_xy', 'init_device_battery_shape': 'device_battery',
         'init_missing_array': 'device_xy', 'actions_too_few_slots': 'action',
         'actions_wrong_uavs': 'action', 'actions_nan': 'finite', 'actions_inf': 'finite'}


def _assert_clean_failure(r: subprocess.CompletedProcess, out: Path, word: str) -> None:
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert 'Traceback' not in r.stderr
    assert word in lines[0]
    assert not out.exists()


@pytest.mark.parametrize('case', sorted(WORDS))
def test_bad_arrays(tmp_path, case):
    i, a = write(tmp_path, *_bad(case))
    out = tmp_path / 'out.npz'
    r = cli('--params', str(PARAMS), '--init', str(i), '--actions', str(a), '--out', str(out))
    _assert_clean_failure(r, out, WORDS[case])


@pytest.mark.parametrize('which', ['params', 'init', 'actions', 'garbage_init'])
def test_missing_or_unreadable_files(tmp_path, which):
    i, a = write(tmp_path, *good_inputs())
    params = PARAMS
    if which == 'params':
        params = tmp_path / 'nope.yaml'
    elif which == 'init':
        i = tmp_path / 'nope_init.npz'
    elif which == 'actions':
        a = tmp_path / 'nope_actions.npz'
    else:
        i.write_text('not an npz')
    out = tmp_path / 'out.npz'
    r = cli('--params', str(params), '--init', str(i), '--actions', str(a), '--out', str(out))
    word = {'params': 'nope.yaml', 'init': 'nope_init.npz', 'actions': 'nope_actions.npz',
            'garbage_init': 'INIT'}[which]
    _assert_clean_failure(r, out, word)
