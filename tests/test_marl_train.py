"""``uav-wet train``: a smoke run per method, exact resume, the CLI flags, refusals."""
import csv
import json
from pathlib import Path

import pytest
import torch

from uav_wet.act.policy_files import load_policy
from uav_wet.cli import build_parser
from uav_wet.cli.train import settings_of
from uav_wet.errors import UserError
from uav_wet.marl.run import CSV_COLUMNS
from uav_wet.marl.settings import Args, args_with, field_help, load_recipe
from uav_wet.marl.train import train
from uav_wet.params import dump_params, Params

torch.set_num_threads(1)

# A short-episode test scenario keeps every run to a fraction of a second.
P = Params().replace(scenario={'n_slots': 20})
TINY = dict(width=16, depth=2, att_dim=8, global_hidden=16, batch_size=32, n_envs=2,
            learning_starts=40, eval_episodes=2, tensorboard=False, progress=False)


@pytest.fixture(scope='module')
def params_file(tmp_path_factory):
    path = tmp_path_factory.mktemp('params') / 'short.yaml'
    path.write_text(dump_params(P))
    return str(path)


@pytest.mark.parametrize('method', ['magrl', 'magrl-hoe', 'magrl-g', 'magrl-hoe-g'])
def test_smoke_run_each_method(tmp_path, params_file, method):
    out = tmp_path / method
    summary = train(Args(params=params_file, method=method, out=str(out), episodes=8,
                         eval_every=2, **TINY))
    assert summary['iterations'] == 4 and summary['updates'] > 50
    with (out / 'progress.csv').open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4 and list(rows[0]) == CSV_COLUMNS
    assert rows[1]['eval_all_satisfied_rate'] != '' and rows[0]['eval_all_satisfied_rate'] == ''
    assert (rows[-1]['qg_loss'] != '') == (method in ('magrl', 'magrl-hoe'))
    cfg = json.loads((out / 'policy' / 'policy.json').read_text())
    assert cfg['method'] == method and cfg['scenario']['params_digest'] == P.digest()
    assert cfg['scenario_params'] == P.to_dict()  # what evaluate --allow-scenario-change reads
    assert cfg['train_params_digest'] == (
        P.digest() if 'hoe' not in method else P.replace(reward={'use_hoe': False}).digest())
    policy = load_policy(out / 'best', P)  # recorded against the scenario file, any method
    assert policy.config['seed'] == 0


def _checkpoint(path):
    return torch.load(path / 'checkpoint.pt', weights_only=True)


def test_resume_equals_uninterrupted(tmp_path, params_file):
    common = dict(params=params_file, eval_every=1, checkpoint_every=1, **TINY)
    full = tmp_path / 'full'
    train(Args(out=str(full), episodes=6, **common))
    part = tmp_path / 'part'
    train(Args(out=str(part), episodes=2, **common))
    with pytest.raises(UserError, match='already holds a run'):
        train(Args(out=str(part), episodes=6, **common))
    with pytest.raises(UserError, match='differ'):
        train(Args(out=str(part), episodes=6, resume=True, **{**common, 'lr': 1e-3}))
    train(Args(out=str(part), episodes=6, resume=True, **common))
    a, b = _checkpoint(full), _checkpoint(part)
    assert a['progress']['updates'] == b['progress']['updates'] > 0
    for k, v in a['agent']['nets'].items():
        assert torch.equal(v, b['agent']['nets'][k]), k
    for k, v in a['buffer']['data'].items():
        assert torch.equal(v, b['buffer']['data'][k]), k
    assert torch.equal(a['torch_rng'], b['torch_rng'])
    with (full / 'progress.csv').open() as f1, (part / 'progress.csv').open() as f2:
        r1, r2 = list(csv.DictReader(f1)), list(csv.DictReader(f2))
    skip = {'time_s'}
    assert [{k: v for k, v in r.items() if k not in skip} for r in r1] == \
        [{k: v for k, v in r.items() if k not in skip} for r in r2]


def test_every_field_has_help_and_a_flag():
    helps = field_help()
    names = [f for f in Args.__dataclass_fields__]
    assert set(helps) == set(names)
    ns = build_parser().parse_args(['train', '--batch-size', '64', '--no-tensorboard',
                                    '--method', 'magrl-g', '--gamma', '0.9'])
    args = settings_of(ns)
    assert args.batch_size == 64 and args.tensorboard is False and args.method == 'magrl-g'
    assert args.gamma == 0.9 and args.epsilon == 0.8 and args.tau == 0.999
    assert args.buffer_size == 2 ** 17 and args.lr == 2e-4 and args.actor_lr == 3e-4


def test_recipe_then_flags_then_set(tmp_path):
    recipe = tmp_path / 'mine.yaml'
    recipe.write_text('description: a test\nwidth: 32\ngamma: 0.5\nepisodes: 40\n'
                      'critic_norm: true\n')
    ns = build_parser().parse_args(['train', '--recipe', str(recipe), '--gamma', '0.7',
                                    '--set', 'episodes=80', '--set', 'lr=1e-3'])
    args = settings_of(ns)
    assert (args.width, args.gamma, args.episodes, args.lr) == (32, 0.7, 80, 1e-3)
    assert args.critic_norm is True and args.recipe == 'mine' and args.depth == 4
    for bad, word in (('--set=nope=1', 'unknown setting'), ('--set=width=wide', 'int'),
                      ('--set=width', 'KEY=VALUE')):
        with pytest.raises(UserError, match=word):
            settings_of(build_parser().parse_args(['train', bad]))
    with pytest.raises(UserError, match='unknown recipe'):
        settings_of(build_parser().parse_args(['train', '--recipe', 'no-such-recipe']))
    recipe.write_text('width: [1, 2]\n')
    with pytest.raises(UserError, match='width must be int'):
        load_recipe(str(recipe))


@pytest.mark.parametrize('name', ['paper', 'smoke', 'choice', 'choice_rl', 'mlp_shaped'])
def test_shipped_recipes_load(name):
    args = args_with(name, out='x')
    assert args.recipe == name and args.out == 'x'


def test_bad_settings_are_user_errors(tmp_path, params_file):
    with pytest.raises(UserError, match='unknown method'):
        train(Args(params=params_file, method='maddpg', out=str(tmp_path / 'a'), **TINY))
    with pytest.raises(UserError, match='no checkpoint'):
        train(Args(params=params_file, out=str(tmp_path / 'b'), resume=True, **TINY))
    with pytest.raises(UserError, match='epsilon'):
        train(Args(params=params_file, out=str(tmp_path / 'c'), epsilon=0.0, **TINY))


def test_training_reward_reweighting_is_recorded(tmp_path, params_file):
    out = tmp_path / 'xi2'
    train(Args(params=params_file, out=str(out), episodes=2, train_xi2=1e-6, speed_map='relu',
               heading_scale=2.0, **TINY))
    cfg = json.loads((out / 'policy' / 'policy.json').read_text())
    assert cfg['scenario']['params_digest'] == P.digest()
    assert cfg['train_params_digest'] == P.replace(reward={'xi2': 1e-6}).digest()
    assert cfg['actor']['speed_map'] == 'relu' and cfg['actor']['heading_scale'] == 2.0
    policy = load_policy(out / 'policy', P)
    assert policy.actor.speed_map == 'relu'



def test_recipes_restate_no_default():
    """A shipped recipe holds what differs from the defaults, nothing else."""
    from dataclasses import asdict

    defaults = asdict(Args())
    for path in sorted((Path(__file__).resolve().parents[1] / 'recipes').glob('*.yaml')):
        same = {k: v for k, v in load_recipe(str(path)).items() if defaults[k] == v}
        assert same == {}, path.name
