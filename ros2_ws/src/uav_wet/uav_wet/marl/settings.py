"""Every setting of a training run, grouped by concern, each group checked in one place, and the
one way settings are read.

:class:`Args` is the settings object every trainer takes (CleanRL's convention: dataclass fields,
one docstring line per field). Its fields come in four groups, each a dataclass with its allowed
values and a ``check``:

* :class:`RunSettings`: the run and its files (scenario, folder, seed, budget, evaluation,
  checkpoints, device);
* :class:`MethodSettings`: the method of Sec. V-A and the networks;
* :class:`LearnerSettings`: the update (SAC and the global critic), its data and the training
  reward;
* :class:`ImitationSettings`: demonstrations (RLPD) and DAgger before RL.

Every front door reads settings through :func:`settings_from` (defaults, then a recipe, then the
values given, each converted to its field's type, then :meth:`Args.check`): ``uav-wet train``'s
flags and ``--set`` items, ``uav-wet up --train --train-param NAME:=VALUE``, the central
controller's ``train.<name>`` parameters, sweep files and :func:`args_with` in Python.

A recipe (``recipes/<name>.yaml``, after RL Zoo's hyperparameter files) is a mapping of field
names to values that differ from the defaults, with an optional ``description``. NAME is a file
path or a name looked up in ``./recipes`` and in the repository's ``recipes/``; its name is
recorded in the run's config and policies.
"""
from __future__ import annotations

import ast
from dataclasses import asdict, dataclass, fields
import difflib
import inspect
import math
from pathlib import Path
from typing import Any

import yaml

from uav_wet.act.choice_actor import DECODES
from uav_wet.act.mlp_actor import OBS_MODES, SPEED_MAPS
from uav_wet.errors import UserError
from uav_wet.paths import REPO


@dataclass(frozen=True)
class Method:
    """A learning method of the paper's Sec. V-A."""

    name: str
    use_hoe: bool  # reward eq. (10) with HoE (false: eq. (19)'s re-expressed reward)
    global_training: bool  # train Q_G / V_G and mix Q_G into the local targets (false: eps = 1)


METHODS = {
    'magrl': Method('magrl', True, True),
    'magrl-hoe': Method('magrl-hoe', False, True),
    'magrl-g': Method('magrl-g', True, False),
    'magrl-hoe-g': Method('magrl-hoe-g', False, False),
}
ACTORS = ('mlp', 'choice')
DEMONSTRATORS = ('planner', 'greedy')
DEVICES = ('cpu', 'cuda')


def _one_of(name: str, value: str, allowed: Any) -> None:
    if value not in allowed:
        raise UserError(f'unknown {name} {value!r}; allowed: {", ".join(allowed)}')


def _at_least(obj: Any, low: int | float, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (value >= low and math.isfinite(value)):
            raise UserError(f'--{name.replace("_", "-")} must be >= {low}, got {value}')


def _within(obj: Any, name: str, low: float, high: float, closed: str = '[)') -> None:
    value = getattr(obj, name)
    above = value >= low if closed[0] == '[' else value > low
    below = value <= high if closed[1] == ']' else value < high
    if not (above and below):
        raise UserError(f'--{name.replace("_", "-")} must be in {closed[0]}{low:g}, '
                        f'{high:g}{closed[1]}, got {value}')


@dataclass
class RunSettings:
    """The run and its files."""

    params: str = 'params/paper_test.yaml'
    """scenario parameter file (ROS 2 format)"""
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
    max_minutes: float = 0.0
    """stop (checkpoint and policy written) after this much training time; 0: no limit"""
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
    device: str = 'cpu'
    """torch device of the learner (cpu, cuda)"""
    threads: int = 1
    """torch CPU threads (0: torch's default; 1 is fastest on a shared 2-core machine)"""
    tensorboard: bool = True
    """write TensorBoard logs to OUT/tb"""
    progress: bool = True
    """show a tqdm progress bar"""

    def check_run(self) -> None:
        _at_least(self, 1, 'episodes', 'n_envs', 'eval_episodes')
        _at_least(self, 0, 'eval_every', 'checkpoint_every', 'eval_seed', 'threads',
                  'max_minutes', 'seed')
        if self.device.split(':')[0] not in DEVICES:
            raise UserError(f'unknown device {self.device!r}; allowed: cpu, cuda, cuda:N')


@dataclass
class MethodSettings:
    """The method of Sec. V-A and the networks."""

    method: str = 'magrl'
    """magrl | magrl-hoe (reward without HoE) | magrl-g (no global critic) | magrl-hoe-g"""
    actor: str = 'mlp'
    """mlp (the paper's Actor_L: [V, phi, C] from an MLP) | choice (chooses a device or loiter
    and WET, then flies there: a deviation, uav_wet.act.choice_actor)"""
    width: int = 256
    """hidden width of the local networks (paper: 256)"""
    depth: int = 4
    """linear layers of the local networks (paper: 4)"""
    att_dim: int = 64
    """value width of the global attention block (paper silent)"""
    global_hidden: int = 256
    """hidden FC width of the global networks (paper silent)"""
    obs_mode: str = 'device_xy'
    """mlp actor input: device_xy (s_u plus relative device positions) | paper (s_u only)"""
    near_scale: float = 10.0
    """metres of the tanh(dx / near_scale) device-offset feature (device_xy mode)"""
    heading_scale: float = 1.0
    """mlp actor heading = wrap(k pi a): 1 maps [-1, 1] onto [-pi, pi]; 2 keeps west unsaturated"""
    speed_map: str = 'affine'
    """mlp actor speed: affine ([0, V_max]) | relu (V_max max(a, 0)) | cartesian (v = V_max a0,
    a1)"""
    choice_hidden: int = 64
    """hidden width of the choice actor"""
    choice_decode: str = 'independent'
    """choice actor, deterministic decisions: independent (each UAV its best option) |
    matching (the team's scores decoded jointly, a device to one UAV only; every agent computes
    it from team_state)"""
    critic_hidden: int = 32
    """hidden width of the choice actor's critics (local Q and V, the global encoders)"""
    critic_norm: bool = False
    """LayerNorm in the local critics (RLPD, Ball et al. 2023; choice actor)"""

    def check_method(self) -> None:
        _one_of('method', self.method, METHODS)
        _one_of('actor', self.actor, ACTORS)
        _one_of('obs_mode', self.obs_mode, OBS_MODES)
        _one_of('speed_map', self.speed_map, SPEED_MAPS)
        _one_of('choice_decode', self.choice_decode, DECODES)
        _at_least(self, 1, 'width', 'depth', 'att_dim', 'global_hidden', 'choice_hidden',
                  'critic_hidden')
        for name in ('near_scale', 'heading_scale'):
            _within(self, name, 0.0, math.inf, '()')


@dataclass
class LearnerSettings:
    """The update (SAC per UAV and the global critic), its data and the training reward."""

    buffer_size: int = 2 ** 17
    """replay buffer capacity in joint transitions (paper Table II)"""
    batch_size: int = 128
    """mini-batch size (paper Table II)"""
    learning_starts: int = 2000
    """transitions collected with uniformly random actions before the first update"""
    updates_per_step: float = 1.0
    """MAGRL updates per vector step (fractions accumulate)"""
    gamma: float = 0.985
    """discount factor (paper Table II)"""
    epsilon: float = 0.8
    """weight of the local target in y_Lj, eq. (15) (paper Table II; 1 for the -g methods)"""
    tau: float = 0.999
    """soft-update weight of the old target, phi1 <- tau phi1 + (1 - tau) phi0 (paper)"""
    lr: float = 2e-4
    """learning rate of the critics (paper Sec. V)"""
    actor_lr: float = 3e-4
    """learning rate of Actor_L (paper Sec. V)"""
    alpha_lr: float = 2e-4
    """learning rate of the temperatures (paper Table II)"""
    init_alpha: float = 0.05
    """initial temperature of every UAV (paper silent)"""
    target_entropy: float = -3.0
    """SAC target entropy, -dim(A) (the paper's |s_u| diverges; docs/model.md); choice actor:
    see choice_entropy"""
    choice_entropy: float = 0.05
    """choice actor: SAC target entropy as a fraction of log(number of options)"""
    actor_warmup: int = 0
    """choice actor: the first updates train only the critics (the actor and its temperature
    wait), so that a pretrained actor meets critics that know its values"""
    cql_weight: float = 0.0
    """choice actor: weight of the conservative term of CQL(H) (Kumar et al. 2020) in the local
    critics' loss, logsumexp over the options of Q(s, .) minus Q(s, a) of the batch's option,
    which keeps the values of options the data never took from running away (0: off)"""
    train_xi0: float = -1.0
    """training-reward weight xi0 of the charging term, eq. (9) (-1: the parameter file's)"""
    train_xi2: float = -1.0
    """training-reward weight xi2 of the battery term, eq. (10) (-1: the parameter file's)"""
    shaping_k: float = 0.0
    """training-only shaping g Phi(s') - Phi(s), Phi = -k (n_unsat + c deficit + d_u / diag)"""
    shaping_gamma: float = -1.0
    """g of the shaping: -1 = gamma (Ng et al. 1999, policy-invariant); 1 = progress reward"""
    shaping_charge: float = 0.0
    """c: weight of the summed device deficit max(1 - B_i / B^thr, 0) in the shaping Phi"""

    def check_learner(self) -> None:
        _at_least(self, 1, 'buffer_size', 'batch_size')
        _at_least(self, 0, 'learning_starts', 'updates_per_step', 'actor_warmup', 'shaping_k',
                  'shaping_charge', 'lr', 'actor_lr', 'alpha_lr', 'cql_weight')
        _within(self, 'gamma', 0.0, 1.0, '[]')
        _within(self, 'epsilon', 0.0, 1.0, '(]')
        _within(self, 'tau', 0.0, 1.0, '[)')
        _within(self, 'init_alpha', 0.0, math.inf, '()')
        _within(self, 'choice_entropy', 0.0, 1.0, '[)')
        if not math.isfinite(self.target_entropy):
            raise UserError(f'--target-entropy must be a number, got {self.target_entropy}')
        for name in ('train_xi0', 'train_xi2'):
            value = getattr(self, name)
            if not (value == -1.0 or 0.0 <= value < math.inf):
                raise UserError(f'--{name.replace("_", "-")} must be -1 (the parameter '
                                f"file's) or a number >= 0, got {value}")
        if not (self.shaping_gamma == -1.0 or 0.0 <= self.shaping_gamma <= 1.0):
            raise UserError(f'--shaping-gamma must be -1 (use --gamma) or in [0, 1], got '
                            f'{self.shaping_gamma}')


@dataclass
class ImitationSettings:
    """Learning from the demonstrator: demonstrations in the batch (RLPD) and DAgger."""

    demonstrator: str = 'planner'
    """baseline that demonstrates and labels (planner | greedy)"""
    demo_episodes: int = 0
    """episodes of the demonstrator in a demonstration buffer (RLPD; 0: none)"""
    demo_ratio: float = 0.5
    """share of every mini-batch drawn from the demonstration buffer (RLPD: 0.5)"""
    bc_weight: float = 0.0
    """weight of a behaviour-cloning term (cross-entropy to the demonstrator's option) in the
    actor loss, on the demonstration part of each batch (choice actor)"""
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
    scenario_sizes: str = ''
    """choice actor: comma-separated UAVs x devices pairs (e.g. '3x8,4x12,8x40') whose
    scenarios the DAgger rounds cycle through besides the parameter file's and those of
    device_counts (a curriculum over team sizes); the periodic evaluations then pool every
    size's episodes, and the policy file serves the UAV and device counts between the smallest
    and the largest trained (policy.json ``generalises``); empty: the file's team size only"""
    init_policy: str = ''
    """start the actor from this policy folder (same actor kind and sizes)"""
    kl_weight: float = 0.0
    """choice actor: weight beta of KL(pi || pi_0) in the actor loss and in the soft value
    target, pi_0 a frozen copy of the actor as it is when it starts to learn by RL (after
    DAgger, init_policy and actor_warmup): KL-regularised RL towards the imitation policy, which
    lets the critics move the actor only where they outweigh the anchor (0: off)"""
    kl_half_life: int = 0
    """choice actor: updates of the actor after which kl_weight has halved (a decaying anchor;
    0: constant)"""

    def check_imitation(self) -> None:
        _one_of('demonstrator', self.demonstrator, DEMONSTRATORS)
        _at_least(self, 0, 'demo_episodes', 'dagger_iterations', 'dagger_updates', 'bc_weight',
                  'dagger_lr', 'kl_weight', 'kl_half_life')
        _at_least(self, 1, 'dagger_envs', 'dagger_batch')
        _within(self, 'demo_ratio', 0.0, 1.0, '[)')
        self.extra_device_counts()
        self.extra_scenario_sizes()

    def extra_scenario_sizes(self) -> list[tuple[int, int]]:
        """The (U, I) pairs of ``scenario_sizes`` (checked)."""
        out = []
        for item in (v.strip() for v in self.scenario_sizes.split(',')):
            if not item:
                continue
            u, sep, i = item.lower().partition('x')
            try:
                pair = (int(u), int(i)) if sep else None
            except ValueError:
                pair = None
            if pair is None or pair[0] < 1 or pair[1] < 1:
                raise UserError(f'--scenario-sizes must be comma-separated UxI pairs of integers '
                                f'>= 1 (e.g. 3x8,8x40), got {self.scenario_sizes!r}')
            out.append(pair)
        return out

    def extra_device_counts(self) -> list[int]:
        """The device counts of ``device_counts`` (checked)."""
        if not self.device_counts.strip():
            return []
        try:
            counts = [int(v) for v in self.device_counts.split(',') if v.strip()]
        except ValueError:
            raise UserError(f'--device-counts must be comma-separated integers, got '
                            f'{self.device_counts!r}') from None
        if any(c < 1 for c in counts):
            raise UserError(f'--device-counts must be >= 1 each, got {self.device_counts!r}')
        return counts


@dataclass
class Args(ImitationSettings, LearnerSettings, MethodSettings, RunSettings):
    """Every setting of a training run; the paper's values are the defaults where it gives them.
    The fields are those of the four groups (run, method, learner, imitation)."""

    def check(self) -> None:
        """Every check that needs no file: each group's, then those across groups (a
        :class:`UserError` naming the flag and what is allowed)."""
        self.check_run()
        self.check_method()
        self.check_learner()
        self.check_imitation()
        if self.actor == 'choice' and self.demonstrator != 'planner' and \
                (self.dagger_iterations > 0 or self.demo_episodes > 0):
            raise UserError("the choice actor learns from the planner's options: "
                            "--demonstrator planner (greedy's actions are not options)")
        if self.actor == 'mlp' and self.dagger_iterations > 0:
            raise UserError('--dagger-iterations needs --actor choice (DAgger labels options)')
        if self.extra_device_counts() and self.actor != 'choice':
            raise UserError('--device-counts needs --actor choice (only it serves any number of '
                            'devices)')
        if self.extra_scenario_sizes() and self.actor != 'choice':
            raise UserError('--scenario-sizes needs --actor choice (only it serves any team '
                            'size)')
        if self.kl_weight > 0 and self.actor != 'choice':
            raise UserError('--kl-weight needs --actor choice (the anchor is a KL divergence '
                            'between distributions over its options)')
        if self.cql_weight > 0 and self.actor != 'choice':
            raise UserError('--cql-weight needs --actor choice (the conservative term is over '
                            "its options; the mlp actor's actions are continuous)")

    @property
    def method_spec(self) -> Method:
        return METHODS[self.method]


GROUPS = {'run and files': RunSettings, 'method and networks': MethodSettings,
          'learner': LearnerSettings, 'imitation and demonstrations': ImitationSettings}
# Settings that may change when a run is resumed (they do not alter what is computed).
RESUMABLE = frozenset({'episodes', 'resume', 'max_minutes', 'progress', 'tensorboard', 'threads',
                       'out', 'recipe'})
# Settings the central controller sets itself (its run folder; it resumes by itself; no bar, no
# TensorBoard): neither its train.* parameters nor --train-param of uav-wet up.
SET_BY_CONTROLLER = ('out', 'resume', 'progress', 'tensorboard')


def field_help() -> dict[str, str]:
    """The docstring under each :class:`Args` field (CleanRL's convention), on one line."""
    out = {}
    for group in GROUPS.values():
        body = ast.parse(inspect.getsource(group)).body[0].body
        for prev, node in zip(body, body[1:]):
            if isinstance(prev, ast.AnnAssign) and isinstance(node, ast.Expr) and \
                    isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
                out[prev.target.id] = ' '.join(node.value.value.split())
    return out


def field_types() -> dict[str, type]:
    return {f.name: {'int': int, 'float': float, 'str': str, 'bool': bool}[str(f.type)]
            for f in fields(Args)}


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
        near = difflib.get_close_matches(key, types, n=3)
        hint = f' (did you mean {" or ".join(near)}?)' if near else ''
        raise UserError(f'{where}: unknown setting {key!r}{hint}; settings are the flags of '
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


def parse_items(items: list[str], flag: str, sep: str = '=') -> dict[str, Any]:
    """``KEY<sep>VALUE`` items of a repeatable flag (``--set``, ``--train-param`` with
    ``:=``), each value of its field's type; flag spellings (``--batch-size``) work too."""
    out = {}
    for item in items:
        key, found, text = item.partition(sep)
        if not found or (sep == ':=' and '=' in key) or (sep == '=' and key.endswith(':')):
            raise UserError(f'{flag} {item!r}: expected {"NAME" if sep == ":=" else "KEY"}'
                            f'{sep}VALUE')
        key = key.strip().lstrip('-').replace('-', '_')
        out[key] = convert(key, text, f'{flag} {item}')
    return out


def settings_from(recipe: str | None = None, values: dict[str, Any] | None = None,
                  where: str = 'settings') -> Args:
    """The one reader of settings: the defaults, then recipe ``recipe`` (a name or a file),
    then ``values`` (field name -> value or its text), checked (:meth:`Args.check`)."""
    merged: dict[str, Any] = {}
    if recipe:
        merged.update(load_recipe(recipe))
        merged['recipe'] = Path(recipe).stem
    merged.update({k: convert(k, v, where) for k, v in (values or {}).items()})
    args = Args(**merged)
    args.check()
    return args


def args_with(recipe: str | None = None, **values: Any) -> Args:
    """:func:`settings_from` in the form of Python keywords (``--recipe NAME --set k=v``)."""
    return settings_from(recipe, values)


def changed(args: Args, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """The settings of ``args`` that differ from the defaults (without ``skip``)."""
    default = asdict(Args())
    return {k: v for k, v in asdict(args).items() if k not in skip and default[k] != v}


__all__ = ['ACTORS', 'Args', 'DEMONSTRATORS', 'GROUPS', 'ImitationSettings', 'LearnerSettings',
           'METHODS', 'Method', 'MethodSettings', 'RESUMABLE', 'RunSettings',
           'SET_BY_CONTROLLER', 'args_with', 'changed', 'convert', 'field_help', 'field_types',
           'load_recipe', 'parse_items', 'recipe_path', 'settings_from']
