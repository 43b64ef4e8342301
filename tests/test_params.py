"""Parameter files: the shipped ones load; every kind of bad value is refused clearly."""
from pathlib import Path

import pytest
import yaml

from uav_wet.params import load_params, ParamError, Params, params_from_dict

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted((ROOT / 'params').glob('*.yaml'))


@pytest.mark.parametrize('path', FILES, ids=lambda p: p.name)
def test_shipped_files_load_and_list_every_key(path):
    params = load_params(path)
    doc = yaml.safe_load(path.read_text())['/**']['ros__parameters']
    assert {g: set(v) for g, v in doc.items()} == \
        {g: set(v) for g, v in params.to_dict().items()}, 'every key of docs/model.md is written'


def test_required_scenarios():
    test = load_params(ROOT / 'params/paper_test.yaml')
    train = load_params(ROOT / 'params/paper_train.yaml')
    assert (test.scenario.n_uavs, test.scenario.n_devices, test.scenario.area) == \
        (2, 3, (200.0, 200.0))
    assert (train.scenario.n_uavs, train.scenario.n_devices, train.scenario.area) == \
        (4, 6, (400.0, 400.0))
    assert test == Params()  # the paper test file is exactly the docs/model.md defaults


def test_defaults_apply_for_missing_keys(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    scenario: {n_uavs: 3}\n')
    p = load_params(f)
    assert p.scenario.n_uavs == 3 and p.scenario.n_devices == 3 and p.channel == Params().channel


@pytest.mark.parametrize('groups, words', [
    ({'scenario': {'n_uavz': 2}}, ['scenario.n_uavz', 'unknown', 'n_uavs']),
    ({'bogus': {}}, ['bogus', 'allowed', 'scenario']),
    ({'scenario': {'n_uavs': 2.5}}, ['scenario.n_uavs', '2.5', 'integer']),
    ({'scenario': {'n_uavs': True}}, ['scenario.n_uavs', 'integer']),
    ({'scenario': {'area': [200.0]}}, ['scenario.area', 'list of 2']),
    ({'scenario': {'slot_length': 0}}, ['scenario.slot_length', '0', '> 0']),
    ({'scenario': {'slot_length': -7.0}}, ['scenario.slot_length', '-7.0', '> 0']),
    ({'scenario': {'altitude': 'high'}}, ['scenario.altitude', 'high', 'number']),
    ({'harvester': {'saturation_dbm': -12.0}}, ['harvester.saturation_dbm', '-12.0',
                                                 'sensitivity']),
    ({'harvester': {'saturation_dbm': -10.0}}, ['harvester.saturation_dbm', 'sensitivity']),
    ({'energy': {'uav_battery_min': 150000.0}}, ['energy.uav_battery_min', '150000.0',
                                                  'uav_battery_max']),
    ({'energy': {'device_battery_max': 5.0}}, ['energy.device_battery_max', 'device_threshold']),
    ({'energy': {'device_initial_range': [5.0, 2.0]}}, ['energy.device_initial_range']),
    ({'rules': {'boundary': 'wrap'}}, ['rules.boundary', 'wrap', 'clip', 'stay']),
    ({'reward': {'use_hoe': 'yes'}}, ['reward.use_hoe', 'true or false']),
    ({'reward': {'similarity_rho2': 0.0}}, ['reward.similarity_rho2']),
    ({'propulsion': {'tip_speed': 0.0}}, ['propulsion.tip_speed', '> 0']),
    ({'channel': {'los_a': float('nan')}}, ['channel.los_a', 'finite']),
])
def test_invalid_values_are_named(tmp_path, groups, words):
    f = tmp_path / 'bad.yaml'
    f.write_text(yaml.safe_dump({'/**': {'ros__parameters': groups}}))
    with pytest.raises(ParamError) as err:
        load_params(f)
    msg = str(err.value)
    assert '\n' not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ParamError, match='cannot read parameter file'):
        load_params(tmp_path / 'nope.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    scenario: {n_uavs: [\n')
    with pytest.raises(ParamError, match='not valid YAML'):
        load_params(bad)
    bad.write_text('- 1\n- 2\n')
    with pytest.raises(ParamError, match='mapping'):
        load_params(bad)


def test_digest_and_replace():
    p = Params()
    q = p.replace(scenario={'n_slots': 50})
    assert q.scenario.n_slots == 50 and p.scenario.n_slots == 100
    assert p.digest() != q.digest() and p.digest() == Params().digest()
    assert params_from_dict(p.to_dict()) == p
    with pytest.raises(ParamError):
        p.replace(scenario={'n_slots': 0})
