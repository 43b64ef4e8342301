"""Every setting of a training run (:class:`Args`, CleanRL's convention: one dataclass, one
docstring line per field), its flags, and *recipes*: named settings in YAML files.

A recipe (``recipes/<name>.yaml``, after RL Zoo's hyperparameter files) is a mapping of
:class:`Args` field names to values, with optional ``description``. ``uav-wet train --recipe
NAME [--set key=value ...]`` starts from the defaults, applies the recipe, then every flag given
on the command line, then the ``--set`` items. NAME is a file path or a name looked up in
``./recipes`` and in the repository's ``recipes/``. The recipe's name is recorded in the run's
config and in its policies.
"""
from __future__ import annotations

import argparse
import ast
from dataclasses import dataclass, fields
import inspect
from pathlib import Path
from typing import Any

import yaml

from uav_wet.errors import UserError
from uav_wet.paths import REPO


@dataclass
class Args:
    """Every setting of a training run; the paper's values are the defaults where it gives them."""

    params: str = 'params/paper_test.yaml'
    """scenario parameter file (ROS 2 format)"""
    method: str = 'magrl'
    """magrl | magrl-hoe (reward without HoE) | magrl-g (no global critic) | magrl-hoe-g"""
    recipe: str = ''
    """the recipe these settings came from (recorded; set by --recipe)"""
    out: str = 'runs/magrl'
    """run folder: logs, checkpoint, policy/ and best/"""
    seed: int = 0
    """seed of the environments, networks, exploration and replay sampling"""
    episodes: int = 2000
    """training episodes over all environments (rounded up to a multiple of n_envs)"""
    n_envs: int = 8
    """environments stepped together for collection"""
    updates_per_step: float = 1.0
    """MAGRL updates per vector step (fractions accumulate)"""
    learning_starts: int = 2000
    """transitions collected with uniformly random actions before the first update"""
    train_xi0: float = -1.0
    """training-reward weight xi0 of the charging term, eq. (9) (-1: the parameter file's)"""
    train_xi2: float = -1.0
    """training-reward weight xi2 of the battery term, eq. (10) (-1: the parameter file's)"""
    gamma: float = 0.985
    """discount factor (paper Table II)"""
    epsilon: float = 0.8
    """weight of the local target in y_Lj, eq. (15) (paper Table II; 1 for the -g methods)"""
    tau: float = 0.999
    """soft-update weight of the old target, phi1 <- tau phi1 + (1 - tau) phi0 (paper)"""
    buffer_size: int = 2 ** 17
    """replay buffer capacity in joint transitions (paper Table II)"""
    batch_size: int = 128
    """mini-batch size (paper Table II)"""
    lr: float = 2e-4
    """learning rate of the critics (paper Sec. V)"""
    actor_lr: float = 3e-4
    """learning rate of Actor_L (paper Sec. V)"""
    alpha_lr: float = 2e-4
    """learning rate of the temperatures (paper Table II)"""
    init_alpha: float = 0.05
    """initial temperature of every UAV (paper silent)"""
    target_entropy: float = -3.0
    """SAC target entropy, -dim(A) (docs/model.md; the paper's |s_u| diverges); choice actor: see
    choice_entropy"""
    width: int = 256
    """hidden width of the local networks (paper: 256)"""
    depth: int = 4
    """linear layers of the local networks (paper: 4)"""
    att_dim: int = 64
    """value width of the global attention block (paper silent)"""
    global_hidden: int = 256
    """hidden FC width of the global networks (paper silent)"""
    heading_scale: float = 1.0
    """actor heading = wrap(k pi a): 1 maps [-1, 1] onto [-pi, pi]; 2 keeps west unsaturated"""
    speed_map: str = 'affine'
    """actor speed: affine ([0, V_max]) | relu (V_max max(a, 0)) | cartesian (v = V_max a0, a1)"""
    shaping_k: float = 0.0
    """training-only shaping g Phi(s') - Phi(s), Phi = -k (n_unsat + c deficit + d_u / diag)"""
    shaping_gamma: float = -1.0
    """g of the shaping: -1 = gamma (Ng et al. 1999, policy-invariant); 1 = progress reward"""
    shaping_charge: float = 0.0
    """c: weight of the summed device deficit max(1 - B_i / B^thr, 0) in the shaping Phi"""
    obs_mode: str = 'device_xy'
    """mlp actor input: device_xy (s_u plus relative device positions) | paper (s_u only)"""
    near_scale: float = 10.0
    """metres of the tanh(dx / near_scale) device-offset feature (device_xy mode)"""
    actor: str = 'mlp'
    """mlp (the paper's Actor_L: [V, phi, C] from an MLP) | choice (chooses a device or loiter
    and WET, then flies there: a deviation, uav_wet.marl.choice)"""
    choice_hidden: int = 64
    """hidden width of the choice actor"""
    choice_decode: str = 'independent'
    """choice actor, deterministic decisions: independent (each UAV its best option) |
    matching (the team's scores decoded jointly, a device to one UAV only; every agent computes
    it from team_state)"""
    critic_hidden: int = 32
    """hidden width of the choice actor's critics (local Q and V, the global encoders)"""
    choice_entropy: float = 0.05
    """choice actor: SAC target entropy as a fraction of log(number of options)"""
    critic_norm: bool = False
    """LayerNorm in the local critics (RLPD, Ball et al. 2023; choice actor)"""
    demo_episodes: int = 0
    """episodes of the demonstrator in a demonstration buffer (RLPD; 0: none)"""
    demo_ratio: float = 0.5
    """share of every mini-batch drawn from the demonstration buffer (RLPD: 0.5)"""
    actor_warmup: int = 0
    """choice actor: the first updates train only the critics (the actor and its temperature
    wait), so that a pretrained actor meets critics that know its values"""
    bc_weight: float = 0.0
    """weight of a behaviour-cloning term (cross-entropy to the demonstrator's option) in the
    actor loss, on the demonstration part of each batch (choice actor)"""
    demonstrator: str = 'planner'
    """baseline that demonstrates and labels (planner | greedy)"""
    dagger_iterations: int = 0
    """imitation before RL: DAgger rounds (roll out, label every state with the demonstrator,
    train on all labels so far); the first round follows the demonstrator (choice actor)"""
    dagger_envs: int = 16
    """environments rolled out per DAgger round"""
    dagger_updates: int = 300
    """cross-entropy updates of the actor per DAgger round"""
    dagger_batch: int = 256
    """mini-batch of the DAgger updates (states)"""
    dagger_lr: float = 1e-3
    """learning rate of the DAgger updates"""
    device_counts: str = ''
    """choice actor: comma-separated device counts whose scenarios the DAgger rounds cycle
    through besides the parameter file's (a curriculum over sizes, e.g. '2,4,8'); empty: only
    the file's"""
    init_policy: str = ''
    """start the actor from this policy folder (same actor kind and sizes)"""
    eval_every: int = 10
    """iterations between deterministic evaluations (0: only at the end)"""
    eval_episodes: int = 20
    """evaluation episodes, seeds eval_seed, eval_seed + 1, ..."""
    eval_seed: int = 1_000_000
    """first evaluation seed (kept apart from the usual test seeds 0..99)"""
    checkpoint_every: int = 10
    """iterations between checkpoints (0: only at the end)"""
    resume: bool = False
    """continue the run in --out from its checkpoint"""
    max_minutes: float = 0.0
    """stop (checkpoint and policy written) after this much training time; 0: no limit"""
    device: str = 'cpu'
    """torch device of the learner (cpu, cuda)"""
    threads: int = 1
    """torch CPU threads (0: torch's default; 1 is fastest on a shared 2-core machine)"""
    tensorboard: bool = True
    """write TensorBoard logs to OUT/tb"""
    progress: bool = True
    """show a tqdm progress bar"""


# Settings that may change when a run is resumed (they do not alter what is computed).
RESUMABLE = {'episodes', 'resume', 'max_minutes', 'progress', 'tensorboard', 'threads', 'out',
             'recipe'}


def field_help() -> dict[str, str]:
    """The docstring under each :class:`Args` field (CleanRL's convention), on one line."""
    tree = ast.parse(inspect.getsource(Args))
    body = tree.body[0].body
    out = {}
    for prev, node in zip(body, body[1:]):
        if isinstance(prev, ast.AnnAssign) and isinstance(node, ast.Expr) and \
                isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
            out[prev.target.id] = ' '.join(node.value.value.split())
    return out


def field_types() -> dict[str, type]:
    return {f.name: {'int': int, 'float': float, 'str': str, 'bool': bool}[str(f.type)]
            for f in fields(Args)}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--recipe``, ``--set`` and one flag per :class:`Args` field (``--batch-size`` for
    ``batch_size``). Flags default to "not given" so that a recipe's values survive them."""
    helps = field_help()
    parser.add_argument('--recipe', dest='recipe', default=None, metavar='NAME',
                        help='named settings: recipes/NAME.yaml or a YAML file (see '
                             '`ls recipes`); flags given besides it override it')
    parser.add_argument('--set', dest='set_items', action='append', default=[],
                        metavar='KEY=VALUE', help='override one setting (repeatable), e.g. '
                                                  '--set episodes=400')
    for f in fields(Args):
        if f.name == 'recipe':
            continue
        flag = '--' + f.name.replace('_', '-')
        if f.type in ('bool', bool):
            parser.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction,
                                default=None, help=f'{helps.get(f.name, "")} (default: '
                                                   f'{f.default})')
        else:
            typ = field_types()[f.name]
            parser.add_argument(flag, dest=f.name, type=typ, default=None,
                                metavar=f.name.upper(),
                                help=f'{helps.get(f.name, "")} (default: {f.default})')


def recipe_path(name: str) -> Path:
    """The YAML file of recipe ``name`` (a path, or ``recipes/<name>.yaml`` here or in the
    repository)."""
    p = Path(name)
    if p.suffix in ('.yaml', '.yml') and p.is_file():
        return p
    for folder in (Path.cwd() / 'recipes', REPO / 'recipes'):
        cand = folder / f'{name}.yaml'
        if cand.is_file():
            return cand
    known = sorted({q.stem for folder in (Path.cwd() / 'recipes', REPO / 'recipes')
                    if folder.is_dir() for q in folder.glob('*.yaml')})
    raise UserError(f'unknown recipe {name!r}: no file {name!r} and no recipes/{name}.yaml; '
                    f'known recipes: {", ".join(known) or "none"}')


def convert(key: str, value: Any, where: str) -> Any:
    """``value`` as the type of :class:`Args` field ``key`` (strings parsed), or a
    :class:`UserError` naming ``where``."""
    types = field_types()
    if key not in types:
        raise UserError(f'{where}: unknown setting {key!r}; settings are the flags of '
                        '`uav-wet train --help` with _ for -')
    typ = types[key]
    if isinstance(value, str) and typ is not str:
        text = value.strip()
        if typ is bool:
            low = text.lower()
            if low not in ('true', 'false', '1', '0', 'yes', 'no'):
                raise UserError(f'{where}: {key} must be true or false, got {value!r}')
            return low in ('true', '1', 'yes')
        try:
            if typ is int:
                number = float(text)
                if not number.is_integer():
                    raise ValueError(text)
                return int(number)
            return typ(text)
        except ValueError:
            raise UserError(f'{where}: {key} must be {typ.__name__}, got {value!r}') from None
    if typ is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if typ is int and isinstance(value, float) and value.is_integer():
        return int(value)
    if not isinstance(value, typ) or (typ is int and isinstance(value, bool)):
        raise UserError(f'{where}: {key} must be {typ.__name__}, got {value!r}')
    return value


def load_recipe(name: str) -> dict[str, Any]:
    """The settings of recipe ``name`` (checked: known keys, right types)."""
    path = recipe_path(name)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise UserError(f'recipe {str(path)!r} is not valid YAML: {exc}') from None
    if not isinstance(data, dict):
        raise UserError(f'recipe {str(path)!r} must be a mapping of settings')
    data.pop('description', None)
    return {k: convert(k, v, f'recipe {str(path)!r}') for k, v in data.items()}


def parse_set(items: list[str]) -> dict[str, Any]:
    out = {}
    for item in items:
        if '=' not in item:
            raise UserError(f'--set {item!r}: expected KEY=VALUE')
        k, v = item.split('=', 1)
        k = k.strip().replace('-', '_')
        out[k] = convert(k, v, f'--set {item}')
    return out


def args_from(ns: argparse.Namespace) -> Args:
    """:class:`Args` from the parsed flags: defaults, then the recipe, then the flags given,
    then ``--set``."""
    values: dict[str, Any] = {}
    if getattr(ns, 'recipe', None):
        values.update(load_recipe(ns.recipe))
        values['recipe'] = Path(ns.recipe).stem
    for f in fields(Args):
        v = getattr(ns, f.name, None)
        if f.name != 'recipe' and v is not None:
            values[f.name] = v
    values.update(parse_set(getattr(ns, 'set_items', []) or []))
    return Args(**values)


def args_with(recipe: str | None = None, **overrides: Any) -> Args:
    """:class:`Args` from a recipe name (or none) and overrides (the Python form of
    ``--recipe NAME --set k=v``)."""
    values: dict[str, Any] = {}
    if recipe:
        values.update(load_recipe(recipe))
        values['recipe'] = Path(recipe).stem
    values.update({k: convert(k, v, 'settings') for k, v in overrides.items()})
    return Args(**values)


__all__ = ['Args', 'RESUMABLE', 'add_arguments', 'args_from', 'args_with', 'convert',
           'field_help', 'field_types', 'load_recipe', 'parse_set', 'recipe_path']
