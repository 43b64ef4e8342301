"""`uav-wet plot episode --gif`: an animated GIF of one episode, one frame per state t = 0..T."""
from pathlib import Path

import numpy as np
from PIL import Image, ImageChops
import pytest

from uav_wet.act.evaluate import episode_record, evaluate
from uav_wet.cli import main
from uav_wet.errors import UserError
from uav_wet.params import load_params
from uav_wet.viz.animation import animate_episode, device_colors

PARAMS = Path(__file__).resolve().parents[1] / 'params' / 'paper_test.yaml'


@pytest.fixture(scope='module')
def episode():
    params = load_params(PARAMS)
    rec = episode_record(evaluate(params, 'greedy', 1, 0, record=True)['record'], 0)
    return params, rec


def first_slots(rec, t):
    """The record of the first ``t`` slots (states 0..t)."""
    return {k: v[:t + 1] if k in ('uav_xy', 'uav_battery', 'device_battery', 'hoe') else
            v[:t] if k in ('wet', 'harvested', 'reward', 'penalty') else v for k, v in rec.items()}


def test_gif_has_a_frame_per_state(episode, tmp_path):
    params, rec = episode  # the full T = 100 through the command line below
    path = animate_episode(params, first_slots(rec, 40), tmp_path / 'sub' / 'ep.gif', fps=5,
                           dpi=40)
    assert path == tmp_path / 'sub' / 'ep.gif'
    assert [p.name for p in path.parent.iterdir()] == ['ep.gif']  # no temporary file left
    with Image.open(path) as im:
        assert im.format == 'GIF' and im.n_frames == 41
        assert im.info['duration'] == 200
        size = im.size
        im.seek(0)
        first = im.convert('RGB')
        im.seek(im.n_frames // 2)
        middle = im.convert('RGB')
    assert first.size == middle.size == size and size[0] > size[1]  # battery panel at the side
    assert ImageChops.difference(first, middle).getbbox() is not None


def test_size_follows_dpi_without_battery_panel(episode, tmp_path):
    params, rec = episode
    short = {k: v for k, v in first_slots(rec, 5).items() if k != 'uav_battery'}
    a = animate_episode(params, short, tmp_path / 'a.gif', dpi=40)
    b = animate_episode(params, short, tmp_path / 'b.gif', dpi=80)
    with Image.open(a) as ia, Image.open(b) as ib:
        assert ia.n_frames == 6 and ib.n_frames == 6
        assert abs(ib.size[0] - 2 * ia.size[0]) <= 1 and abs(ib.size[1] - 2 * ia.size[1]) <= 1
        assert ia.size[0] < ia.size[1] * 1.2  # no battery panel: about square


def test_device_colors():
    rgb = device_colors(np.array([10.0, 1.0, 1.0]), np.array([5.0, 0.0, 20.0]), 10.0)
    np.testing.assert_allclose(rgb, [[0.1, 0.8, 0.2], [1.0, 0.9, 0.0], [1.0, 0.0, 0.0]])


def test_missing_key_is_named(episode, tmp_path):
    params, rec = episode
    with pytest.raises(UserError, match='lacks hoe'):
        animate_episode(params, {k: v for k, v in rec.items() if k != 'hoe'}, tmp_path / 'x.gif')
    with pytest.raises(UserError, match='lacks uav_xy, wet'):
        animate_episode(params, {'device_xy': rec['device_xy'], 'device_battery': 0, 'hoe': 0},
                        tmp_path / 'x.gif')
    assert not (tmp_path / 'x.gif').exists()


def test_cli_writes_the_gif(tmp_path, capsys):
    out = tmp_path / 'plots'
    assert main(['plot', 'episode', '--params', str(PARAMS), '--policy', 'greedy', '--seed', '0',
                 '--out', str(out), '--gif', str(out / 'ep.gif'), '--fps', '20']) == 0
    printed = capsys.readouterr().out.split()
    assert str(out / 'ep.gif') in printed and str(out / 'trajectories.png') in printed
    with Image.open(out / 'ep.gif') as im:
        assert im.n_frames == load_params(PARAMS).scenario.n_slots + 1 == 101
        assert im.info['duration'] == 50


def test_cli_bad_fps_is_one_line(tmp_path, capsys):
    assert main(['plot', 'episode', '--params', str(PARAMS), '--policy', 'greedy', '--out',
                 str(tmp_path / 'x'), '--gif', str(tmp_path / 'ep.gif'), '--fps', '0']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and '--fps must be >= 1, got 0' in err
    assert not (tmp_path / 'x').exists() and not (tmp_path / 'ep.gif').exists()
