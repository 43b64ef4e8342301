"""`uav-wet plot`: Fig. 2 curves from training run folders, Figs. 3-5 of one episode."""
import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from uav_wet.viz.plots import _mean_ci

CLI = [sys.executable, '-m', 'uav_wet.cli', 'plot']


def fake_run(folder, method, seed):
    folder.mkdir()
    (folder / 'config.json').write_text(json.dumps({'args': {'method': method, 'seed': seed}}))
    rng = np.random.default_rng(seed)
    with (folder / 'progress.csv').open('w', newline='') as f:
        w = csv.DictWriter(f, ['iteration', 'episodes', 'return', 'h_total'])
        w.writeheader()
        for it in range(60):
            w.writerow({'iteration': it, 'episodes': 8 * (it + 1),
                        'return': '' if it % 7 == 0 else it + rng.normal(),
                        'h_total': 1000 - 10 * it + rng.normal()})
    return folder


def test_curves_of_two_methods(tmp_path):
    runs = [fake_run(tmp_path / f'{m}{s}', m, s) for m in ('magrl', 'magrl-g') for s in range(2)]
    out = tmp_path / 'plots'
    subprocess.run([*CLI, 'curves', *map(str, runs), '--out', str(out), '--window', '5'],
                   check=True, capture_output=True)
    for name in ('training_reward.png', 'training_h_total.png'):
        assert (out / name).stat().st_size > 10_000


def test_mean_ci_is_the_normal_interval():
    x = np.arange(10.0)
    mean, half = _mean_ci([(x, x), (x, x + 2.0)], x, window=1)
    np.testing.assert_allclose(mean, x + 1.0)
    np.testing.assert_allclose(half, 1.96 * np.sqrt(2.0) / np.sqrt(2))


@pytest.mark.parametrize('args, words', [
    (['curves', '/nonexistent/run', '--out', 'x'], 'not a readable training run'),
    (['episode', '--params', '/nonexistent.yaml', '--policy', 'greedy', '--out', 'x'],
     'cannot read parameter file'),
])
def test_bad_input_is_one_line(tmp_path, args, words):
    p = subprocess.run([*CLI, *args], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2 and words in p.stderr and 'Traceback' not in p.stderr
    assert not (tmp_path / 'x').exists()


def test_episode_plots(tmp_path):
    from pathlib import Path
    params = Path(__file__).resolve().parents[1] / 'params' / 'paper_test.yaml'
    subprocess.run([*CLI, 'episode', '--params', str(params), '--policy', 'greedy', '--seed',
                    '2', '--out', str(tmp_path)], check=True, capture_output=True)
    assert (tmp_path / 'trajectories.png').exists() and (tmp_path / 'wet_decisions.png').exists()


def test_curves_grouped_by_label_with_evaluations(tmp_path):
    from uav_wet.viz.plots import read_run

    folder = tmp_path / 'run'
    folder.mkdir()
    (folder / 'config.json').write_text(json.dumps({'args': {'method': 'magrl'}}))
    with (folder / 'progress.csv').open('w', newline='') as f:
        w = csv.DictWriter(f, ['iteration', 'episodes', 'return', 'h_total',
                               'eval_all_satisfied_rate'])
        w.writeheader()
        for it in range(20):
            w.writerow({'iteration': it + 1, 'episodes': 8 * (it + 1), 'return': it,
                        'h_total': 100 - it, 'eval_all_satisfied_rate':
                        it / 20 if it % 5 == 4 else ''})
    label, cols = read_run(f'distributed={folder}')
    assert label == 'distributed' and cols['eval_episodes'].tolist() == [40, 80, 120, 160]
    assert read_run(folder)[0] == 'magrl'
    out = tmp_path / 'plots'
    subprocess.run([*CLI, 'curves', f'a={folder}', f'b={folder}', '--out', str(out)],
                   check=True, capture_output=True)
    assert (out / 'training_eval.png').stat().st_size > 10_000


def test_curves_against_training_time_include_the_imitation_rounds(tmp_path):
    """--x time: the evaluations of a run's DAgger rounds (imitation.csv) come first."""
    from uav_wet.marl.settings import args_with
    from uav_wet.marl.train import train
    from uav_wet.params import dump_params, Params
    from uav_wet.viz.plots import read_run

    path = tmp_path / 'p.yaml'
    path.write_text(dump_params(Params().replace(scenario={'n_slots': 20})))
    train(args_with('smoke', params=str(path), out=str(tmp_path / 'run'), dagger_iterations=2,
                    progress=False))
    _, cols = read_run(tmp_path / 'run')
    assert cols['eval_time_s'].size == cols['eval_episodes'].size + 2
    assert (np.diff(cols['eval_time_s']) >= 0).all()
    out = tmp_path / 'plots'
    subprocess.run([*CLI, 'curves', str(tmp_path / 'run'), '--out', str(out), '--x', 'time',
                    '--window', '1'], check=True, capture_output=True)
    assert (out / 'training_eval_hoe.png').stat().st_size > 10_000
    fake = fake_run(tmp_path / 'old', 'magrl', 0)  # no time_s column: refused, one line
    p = subprocess.run([*CLI, 'curves', str(fake), '--out', str(tmp_path / 'o'), '--x', 'time'],
                       capture_output=True, text=True)
    assert p.returncode == 2 and 'time_s' in p.stderr and 'Traceback' not in p.stderr


def test_episode_legends_name_the_uavs_as_bag_info_and_the_live_page(tmp_path, monkeypatch):
    """The figures name UAV k ``UAV-(k+1) (/uav<k>)``: the trajectories' and batteries' legends,
    the WET panels' axes, as ``uav-wet bag info`` and the live page do."""
    from pathlib import Path

    from uav_wet.act.evaluate import episode_record, evaluate
    from uav_wet.params import load_params
    from uav_wet.viz import plots

    params = load_params(Path(__file__).resolve().parents[1] / 'params' / 'paper_test.yaml')
    record = episode_record(evaluate(params, 'greedy', 1, 2, record=True)['record'], 0)
    figures = {}

    def keep(fig, path):
        figures[path.name] = [t.get_text() for ax in fig.axes if ax.get_legend()
                              for t in ax.get_legend().get_texts()] + \
            [ax.get_ylabel() for ax in fig.axes]
        return path
    monkeypatch.setattr(plots, '_save', keep)
    plots.plot_episode(params, record, tmp_path)
    names = ['UAV-1 (/uav0)', 'UAV-2 (/uav1)']
    assert [plots.uav_label(k) for k in range(2)] == names
    for name in ('trajectories.png', 'uav_battery.png', 'wet_decisions.png'):
        assert set(names) <= set(figures[name]), (name, figures[name])
