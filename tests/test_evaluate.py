"""``uav-wet evaluate``: its JSON (docs/interfaces.md), seeding, the baselines, bad input."""
import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from uav_wet.act.evaluate import episode_record, evaluate, stacked_initial_conditions
from uav_wet.errors import UserError
from uav_wet.params import load_params
from uav_wet.sim import initial_condition

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / 'params'
PAPER_TEST = load_params(PARAMS / 'paper_test.yaml')
HARD = load_params(PARAMS / 'hard.yaml')

EPISODE_FIELDS = {'seed', 'h_total', 'hoe_area', 'satisfied', 'uav_battery_final', 'collisions',
                  'out_of_area', 'slots_to_all_satisfied'}
SUMMARY_FIELDS = {'episodes', 'all_satisfied_rate', 'h_total_mean', 'hoe_area_mean',
                  'slots_to_all_satisfied_median', 'uav_battery_final_min',
                  'battery_constraint_rate'}


def cli(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'uav_wet.cli', *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_cli_writes_the_contract_json_and_greedy_serves_paper_test(tmp_path):
    out = tmp_path / 'sub' / 'greedy.json'
    r = cli('evaluate', '--params', str(PARAMS / 'paper_test.yaml'), '--policy', 'greedy',
            '--episodes', '20', '--seed', '5', '--json', str(out))
    assert r.returncode == 0, r.stderr
    assert 'all devices satisfied' in r.stdout
    data = json.loads(out.read_text())
    assert set(data) >= {'episodes', 'summary'}
    assert set(data['summary']) == SUMMARY_FIELDS
    assert len(data['episodes']) == 20
    for k, ep in enumerate(data['episodes']):
        assert set(ep) == EPISODE_FIELDS
        assert ep['seed'] == 5 + k
        assert len(ep['satisfied']) == 3 and len(ep['uav_battery_final']) == 2
        assert all(ep['satisfied']) and ep['h_total'] == 0.0
        assert isinstance(ep['slots_to_all_satisfied'], int)
        assert min(ep['uav_battery_final']) >= PAPER_TEST.energy.uav_battery_min
        assert ep['collisions'] == 0 and ep['out_of_area'] == 0
    s = data['summary']
    assert s['episodes'] == 20 and s['all_satisfied_rate'] == 1.0
    assert s['battery_constraint_rate'] == 1.0 and s['h_total_mean'] == 0.0
    assert s['uav_battery_final_min'] == min(min(e['uav_battery_final'])
                                             for e in data['episodes'])
    assert s['hoe_area_mean'] == pytest.approx(np.mean([e['hoe_area'] for e in data['episodes']]))
    assert not list(out.parent.glob('.*.tmp'))  # atomic write leaves no temp file


def test_summary_counts_unsatisfied_episodes_as_t_plus_1():
    res = evaluate(HARD, 'greedy', 8, 0)
    eps = res['episodes']
    slots = [e['slots_to_all_satisfied'] for e in eps]
    assert None in slots  # the hard scenario leaves devices unsatisfied
    for e in eps:
        assert (e['slots_to_all_satisfied'] is None) == (not all(e['satisfied']))
        if all(e['satisfied']):
            assert e['h_total'] == 0.0
        else:
            assert e['h_total'] > 0.0
        assert e['hoe_area'] >= e['h_total']
    t1 = HARD.scenario.n_slots + 1
    want = np.median([t1 if v is None else v for v in slots])
    assert res['summary']['slots_to_all_satisfied_median'] == want
    assert res['summary']['all_satisfied_rate'] == np.mean([all(e['satisfied']) for e in eps])
    assert res['summary']['h_total_mean'] == pytest.approx(np.mean([e['h_total'] for e in eps]))


@pytest.mark.parametrize('policy', ['greedy', 'random', 'hover'])
def test_same_seed_same_result(policy):
    a = evaluate(PAPER_TEST, policy, 4, 11)
    b = evaluate(PAPER_TEST, policy, 4, 11)
    assert a == b
    c = evaluate(PAPER_TEST, policy, 4, 12, record=True)
    assert a != c
    # Episode 1 of seed 11 starts where episode 0 of seed 12 does; a deterministic policy then
    # plays it the same (random draws other actions: only the start is shared).
    a_rec = evaluate(PAPER_TEST, policy, 4, 11, record=True)['record']
    for key in ('device_xy', 'device_battery', 'uav_xy'):
        first = (slice(None),) if key == 'device_xy' else (0,)
        np.testing.assert_array_equal(a_rec[key][1][first], c['record'][key][0][first])
    if policy != 'random':
        assert a['episodes'][1] == c['episodes'][0]


def test_episode_k_is_seed_s_plus_k():
    ic = stacked_initial_conditions(PAPER_TEST, 4, 3)
    one = initial_condition(PAPER_TEST, 5)
    for batched, single in zip(ic, one):
        np.testing.assert_array_equal(batched[2], single)
    batch = evaluate(PAPER_TEST, 'greedy', 4, 3)['episodes']
    alone = evaluate(PAPER_TEST, 'greedy', 1, 5)['episodes'][0]
    assert batch[2] == alone


def test_record_layout_and_consistency_with_the_json():
    res = evaluate(PAPER_TEST, 'greedy', 3, 0, record=True)
    rec = res['record']
    t, u, i = 100, 2, 3
    shapes = {'uav_xy': (3, t + 1, u, 2), 'uav_battery': (3, t + 1, u),
              'device_battery': (3, t + 1, i), 'harvested': (3, t, i), 'hoe': (3, t + 1, i),
              'wet': (3, t, u), 'reward': (3, t, u), 'penalty': (3, t, u),
              'device_xy': (3, i, 2)}
    assert {k: v.shape for k, v in rec.items()} == shapes
    ep = episode_record(rec, 1)
    assert ep['uav_xy'].shape == (t + 1, u, 2)
    assert ep['uav_battery'][-1].tolist() == res['episodes'][1]['uav_battery_final']
    assert ep['hoe'][1:].sum() == res['episodes'][1]['hoe_area']
    assert (ep['uav_battery'][0] == PAPER_TEST.energy.uav_battery_max).all()
    np.testing.assert_array_equal(ep['device_xy'], initial_condition(PAPER_TEST, 1).device_xy)


def test_hover_baseline_misses_devices():
    # Hovering where it starts reaches no device in most episodes: the metrics can fail.
    s = evaluate(PAPER_TEST, 'hover', 10, 0)['summary']
    assert s['all_satisfied_rate'] < 0.5 and s['h_total_mean'] > 0


def test_cli_plots(tmp_path):
    r = cli('evaluate', '--params', str(PARAMS / 'paper_test.yaml'), '--policy', 'greedy',
            '--episodes', '2', '--plots', str(tmp_path / 'plots'), '--json',
            str(tmp_path / 'e.json'))
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in (tmp_path / 'plots').iterdir())
    assert names == ['device_battery.png', 'trajectories.png', 'uav_battery.png',
                     'wet_decisions.png']
    for n in names:
        assert (tmp_path / 'plots' / n).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert (tmp_path / 'e.json').exists()


def test_python_api_rejects_bad_arguments():
    with pytest.raises(UserError, match='episodes'):
        evaluate(PAPER_TEST, 'greedy', 0, 0)
    with pytest.raises(UserError, match='neither a baseline'):
        evaluate(PAPER_TEST, 'no_such_policy', 1, 0)
    with pytest.raises(UserError, match='act'):
        evaluate(PAPER_TEST, object(), 1, 0)


class _NanPolicy:
    def reset(self, n_envs: int) -> None:
        pass

    def act(self, obs, device_xy, t):
        return np.full(obs.shape[:2] + (3,), np.nan)


def test_non_finite_policy_actions_are_a_user_error():
    with pytest.raises(UserError, match='non-finite'):
        evaluate(PAPER_TEST, _NanPolicy(), 2, 0)


PAPER_TEXT = (PARAMS / 'paper_test.yaml').read_text()
BAD_PARAMS = {
    'malformed_yaml': '/**:\n  ros__parameters:\n    scenario: {n_uavs: [1, 2\n',
    'unknown_key': PAPER_TEXT.replace('n_uavs: 2 ', 'n_drones: 2 '),
    'wrong_type': PAPER_TEXT.replace('n_slots: 100', 'n_slots: lots'),
    'saturation_below_sensitivity': PAPER_TEXT.replace('saturation_dbm: 7.0',
                                                       'saturation_dbm: -20.0'),
    'min_above_max_battery': PAPER_TEXT.replace('uav_battery_min: 20000.0',
                                                'uav_battery_min: 200000.0'),
    'non_positive_slot_length': PAPER_TEXT.replace('slot_length: 7.0', 'slot_length: 0.0'),
}
BAD_NAMES = {'malformed_yaml': 'YAML', 'unknown_key': 'n_drones', 'wrong_type': 'n_slots',
             'saturation_below_sensitivity': 'saturation_dbm',
             'min_above_max_battery': 'uav_battery_min',
             'non_positive_slot_length': 'slot_length'}


def _assert_one_line_error(r: subprocess.CompletedProcess, word: str) -> None:
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert 'Traceback' not in r.stderr
    assert word in lines[0]


@pytest.mark.parametrize('case', sorted(BAD_PARAMS))
def test_bad_parameter_file(tmp_path, case):
    assert BAD_PARAMS[case] != PAPER_TEXT or case == 'malformed_yaml'
    bad = tmp_path / 'bad.yaml'
    bad.write_text(BAD_PARAMS[case])
    out = tmp_path / 'out.json'
    r = cli('evaluate', '--params', str(bad), '--policy', 'greedy', '--episodes', '2',
            '--json', str(out))
    _assert_one_line_error(r, BAD_NAMES[case])
    assert not out.exists()


@pytest.mark.parametrize('args,word', [
    (['--params', 'params/no_such.yaml', '--policy', 'greedy'], 'no_such.yaml'),
    (['--params', 'params/paper_test.yaml', '--policy', 'smart'], 'smart'),
    (['--params', 'params/paper_test.yaml', '--policy', 'greedy', '--episodes', '0'],
     'episodes'),
    (['--params', 'params/paper_test.yaml', '--policy', 'greedy', '--episodes', 'ten'],
     'episodes'),
    (['--params', 'params/paper_test.yaml', '--policy', 'greedy', '--seed', '-1'], 'seed'),
    (['--params', 'params/paper_test.yaml', '--policy', 'pyproject.toml'], ''),
])
def test_bad_arguments(tmp_path, args, word):
    out = tmp_path / 'out.json'
    r = cli('evaluate', *args, '--json', str(out))
    _assert_one_line_error(r, word)
    assert not out.exists()


def test_hard_scenario_defeats_greedy_in_most_episodes():
    # params/hard.yaml's promise: greedy leaves a device unsatisfied in >= half of
    # 100 episodes, while keeping the battery constraint.
    s = evaluate(HARD, 'greedy', 100, 0)['summary']
    assert s['all_satisfied_rate'] <= 0.5
    assert s['battery_constraint_rate'] == 1.0
    assert s['h_total_mean'] > 0


def test_report_table(tmp_path, capsys):
    from uav_wet.cli import main
    from uav_wet.experiments.report import ci95

    out = tmp_path / 'r.json'
    repo = Path(__file__).resolve().parents[1]
    assert main(['report', '--params', str(repo / 'params' / 'paper_test.yaml'), '--policy',
                 'greedy', '--policy', 'still=hover', '--episodes', '4', '--seed', '0',
                 '--json', str(out)]) == 0
    text = capsys.readouterr().out
    assert '| greedy | 1.00 | 0.0 +- 0.0 |' in text and '| still | 0.00 |' in text
    figures = json.loads(out.read_text())
    assert figures['still']['policy'] == 'hover' and figures['greedy']['episodes'] == 4
    assert ci95([1.0, 1.0]) == 0.0 and abs(ci95([0.0, 2.0]) - 1.96) < 1e-12


def test_param_overrides_change_the_scenario_of_the_file(tmp_path):
    out = tmp_path / 'six.json'
    r = cli('evaluate', '--params', str(PARAMS / 'paper_test.yaml'), '--param',
            'scenario.n_devices=6', '--param', 'scenario.area=[300, 300]', '--policy', 'planner',
            '--episodes', '3', '--json', str(out))
    assert r.returncode == 0, r.stderr
    ep = json.loads(out.read_text())['episodes'][0]
    assert len(ep['satisfied']) == 6
    for bad, word in (('scenario.n_devicez=6', 'unknown parameter scenario.n_devicez'),
                      ('scenario.n_devices=0', 'scenario.n_devices'),
                      ('n_devices=6', 'GROUP.KEY=VALUE')):
        r = cli('evaluate', '--params', str(PARAMS / 'paper_test.yaml'), '--param', bad,
                '--policy', 'greedy', '--json', str(out) + 'x')
        _assert_one_line_error(r, word)
        assert not Path(str(out) + 'x').exists()


def test_allow_scenario_change_names_every_parameter_that_differs_and_marks_the_results(
        tmp_path):
    """A study of a policy outside its scenario: refused without the switch (the error says
    which); with it every differing parameter is named and the results are marked; what the
    actor cannot read (another U) stays refused."""
    policy = str(ROOT / 'policies' / 'paper_test')
    base = ['evaluate', '--params', str(PARAMS / 'paper_test.yaml'), '--policy', policy,
            '--episodes', '2']
    moved = ['--param', 'scenario.n_slots=80', '--param', 'energy.device_threshold=12']
    out = tmp_path / 'out.json'
    r = cli(*base, *moved, '--json', str(out))
    _assert_one_line_error(r, '--allow-scenario-change')
    assert 'trained for a different scenario' in r.stderr and not out.exists()

    r = cli(*base, *moved, '--allow-scenario-change', '--json', str(out))
    assert r.returncode == 0, r.stderr
    assert "OUTSIDE THE POLICY'S SCENARIO (2 parameters differ)" in r.stdout
    got = json.loads(out.read_text())
    assert got['scenario_changes'] == ['scenario.n_slots: 100 -> 80',
                                       'energy.device_threshold: 10.0 -> 12.0']
    assert got['summary']['outside_training_scenario'] is True

    same = tmp_path / 'same.json'  # its own scenario: nothing to mark
    r = cli(*base, '--allow-scenario-change', '--json', str(same))
    assert r.returncode == 0 and 'OUTSIDE' not in r.stdout, r.stderr
    assert 'scenario_changes' not in json.loads(same.read_text())

    # A choice actor reads any team (set inputs): another U is one more change named.
    team = tmp_path / 'team.json'
    r = cli(*base, '--param', 'scenario.n_uavs=3', '--allow-scenario-change', '--json', str(team))
    assert r.returncode == 0, r.stderr
    got = json.loads(team.read_text())
    assert got['scenario_changes'] == ['scenario.n_uavs: 2 -> 3']
    assert len(got['episodes'][0]['uav_battery_final']) == 3
    # What the actor cannot read stays refused: an mlp actor's inputs are sized for its U, I.
    from support import make_actor
    mlp = make_actor(PAPER_TEST, tmp_path / 'mlp')
    r = cli('evaluate', '--params', str(PARAMS / 'paper_test.yaml'), '--policy', mlp,
            '--episodes', '2', '--param', 'scenario.n_uavs=3', '--allow-scenario-change')
    _assert_one_line_error(r, 'sized for n_uavs 2 (policy) vs 3 (parameters)')


def test_a_refused_policy_names_the_parameters_behind_its_digest(tmp_path):
    """A policy that records its parameters, loaded with others of the same sizes: the refusal
    names each parameter that differs, not only the two digests."""
    import shutil

    from uav_wet.act.policy_files import load_policy
    folder = tmp_path / 'p'
    shutil.copytree(ROOT / 'policies' / 'paper_test', folder)
    config = json.loads((folder / 'policy.json').read_text())
    config['scenario_params'] = PAPER_TEST.to_dict()
    (folder / 'policy.json').write_text(json.dumps(config))
    load_policy(folder, PAPER_TEST)
    other = PAPER_TEST.replace(channel={'tx_power': 2.0}, scenario={'n_slots': 80})
    with pytest.raises(UserError, match='different scenario: params digest') as exc:
        load_policy(folder, other)
    assert str(exc.value).endswith('the parameters that differ, policy -> these: '
                                   f'scenario.n_slots: {PAPER_TEST.scenario.n_slots!r} -> 80, '
                                   f'channel.tx_power: {PAPER_TEST.channel.tx_power!r} -> 2.0')


def test_a_policy_records_every_parameter_of_its_scenario(tmp_path):
    """New policy files carry the whole scenario (``scenario_params``) that
    ``--allow-scenario-change`` compares with; older ones are compared through their
    ``params_file`` when it still has the recorded digest, else only U, I, area and digest."""
    from uav_wet.act.policy_files import parameter_changes, read_policy, training_params

    config, _, _ = read_policy(ROOT / 'policies' / 'paper_test')
    assert 'scenario_params' not in config  # written before: found through params_file
    assert training_params(config) == PAPER_TEST.to_dict()
    config = {**config, 'params_file': str(tmp_path / 'gone.yaml')}
    assert training_params(config) is None
    assert parameter_changes(config, PAPER_TEST.replace(scenario={'n_slots': 80})) == [
        f'params digest {config["scenario"]["params_digest"]} (policy) vs '
        f'{PAPER_TEST.replace(scenario={"n_slots": 80}).digest()} (parameters) (the policy '
        'records no parameters to compare one by one)']
    recorded = {**config, 'scenario_params': PAPER_TEST.to_dict()}
    assert parameter_changes(recorded, PAPER_TEST.replace(channel={'tx_power': 2.0})) == [
        f'channel.tx_power: {PAPER_TEST.channel.tx_power!r} -> 2.0']
