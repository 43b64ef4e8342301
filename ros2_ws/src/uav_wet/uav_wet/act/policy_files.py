"""Policy files: a trained actor of every UAV that loads without unpickling anything.

A policy is a folder holding ``actor.safetensors`` (the actor's weights; its metadata repeats the
JSON config, so the file alone suffices) and ``policy.json``, which records the scenario it was
trained for (U, I, area, T and the parameter file's digest), the actor (``actor.kind``: ``mlp``,
the paper's stacked ``Actor_L`` with its input ``obs``, or ``choice``, the device-choice actor of
:mod:`uav_wet.act.choice_actor` with its constants under ``choice``), the network sizes, the
method, recipe, seed, command and training time.

* :func:`load_policy` (``uav-wet evaluate`` and the ROS 2 agent node): the policy interface
  ``reset(n_envs)`` / ``act(obs, device_xy, t) -> action`` over the numpy actor
  (:func:`deployed_actor`: :class:`~uav_wet.act.mlp_actor.NumpyActor`, deterministic actions
  tanh(mean), or :class:`~uav_wet.act.choice_actor.ChoiceActor`, the best option); a scenario that
  differs from the recorded one is a :class:`~uav_wet.errors.UserError` naming what differs
  (a choice actor serves the team sizes its file declares, :func:`generalised`).
* :func:`read_policy`: a policy's config and checked weights; :func:`write_policy_files`
  writes them (training's side, from the torch networks: :mod:`uav_wet.marl.export`).

Numpy only, like everything in :mod:`uav_wet.act`: an agent process never imports torch.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from safetensors import safe_open, SafetensorError
from safetensors.numpy import load_file, save_file

from uav_wet.act.checksum import check_tensors, CHECKSUM, tensors_digest
from uav_wet.act.mlp_actor import NumpyActor
from uav_wet.errors import UserError
from uav_wet.fileio import atomic_write

FORMAT = 'uav-wet-policy'
VERSION = 1
WEIGHTS = 'actor.safetensors'
CONFIG = 'policy.json'
SCENARIO_PARAMS = 'scenario_params'  # every parameter of the scenario (digest params_digest)


def write_policy_files(folder: str | Path, config: dict[str, Any],
                       arrays: dict[str, np.ndarray]) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    config = {**config, CHECKSUM: tensors_digest(arrays)}  # verified by read_policy
    text = json.dumps(config, indent=2, sort_keys=False) + '\n'
    _atomic(folder / WEIGHTS, lambda p: save_file(arrays, p, metadata={'config': text}))
    _atomic(folder / CONFIG, lambda p: Path(p).write_text(text))
    return folder


def config_of(parts: dict[str, Any], scenario: dict[str, Any],
            info: dict[str, Any]) -> dict[str, Any]:
    return {'format': FORMAT, 'version': VERSION, 'weights': WEIGHTS,
            'scenario': {**scenario, 'params_digest': info['params_digest']}, **parts,
            **{k: v for k, v in info.items() if k != 'params_digest'}}


def agent_policy_config(agent: Any, params: Any, info: dict[str, Any]) -> dict[str, Any]:
    """The JSON config of a learner's actor for the scenario ``params``."""
    s = params.scenario
    return config_of({**agent.policy_parts(), SCENARIO_PARAMS: params.to_dict()},
                     {'n_uavs': s.n_uavs, 'n_devices': s.n_devices,
                      'area': [float(v) for v in s.area], 'n_slots': s.n_slots}, info)


def _atomic(path: Path, write: Any) -> None:
    atomic_write(path, write, 0o644)  # mkstemp's 0600 would hide shipped policies from others


def actor_kind(config: dict[str, Any]) -> str:
    """``mlp`` (the paper's Actor_L) or ``choice`` (the device-choice actor)."""
    actor = config.get('actor')
    return str(actor.get('kind', 'mlp')) if isinstance(actor, dict) else 'mlp'


def deployed_actor(config: dict[str, Any], arrays: dict[str, np.ndarray],
                   where: str = 'policy') -> Any:
    """The numpy actor of a policy config and its arrays: :class:`NumpyActor` or
    :class:`~uav_wet.act.choice_actor.ChoiceActor` (no torch)."""
    kind = actor_kind(config)
    if kind == 'choice':
        from uav_wet.act.choice_actor import ChoiceActor
        return ChoiceActor.from_arrays(config, arrays, where)
    if kind != 'mlp':
        raise UserError(f'policy {where!r} has an unknown actor kind {kind!r} (mlp, choice)')
    return NumpyActor.from_arrays(config, arrays, where)


class MagrlPolicy:
    """The policy interface of ``uav-wet evaluate`` over a deployed (numpy) actor, stateless."""

    def __init__(self, actor: Any):
        self.actor = actor
        self.config = actor.config
        self.kind = 'choice' if hasattr(actor, 'choose') else 'mlp'
        self.scenario_changes: list[str] = []  # parameters unlike its training scenario

    def reset(self, n_envs: int) -> None:
        """Start ``n_envs`` episodes (the actor keeps no per-episode state)."""

    def act(self, obs: np.ndarray, device_xy: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Actions (n, U, 3) for observations (n, U, 2I+3), the device map ``device_xy``
        (n, I, 2) and the slot ``t`` (n,) (read by the choice actor)."""
        if self.kind == 'choice':
            return self.actor.act(obs, device_xy, t)
        return self.actor.act(obs, device_xy)


GENERALISES = 'generalises'  # scenario parameters a policy serves beyond its own: key -> range
SIZES = ('n_uavs', 'n_devices')  # the scenario parameters a policy may generalise over


def generalised(config: dict[str, Any]) -> dict[str, tuple[int, int] | None]:
    """The scenario sizes (``n_uavs``, ``n_devices``) a policy serves besides its recorded ones,
    each with the range it was trained over (None: any). A policy file declares them under
    ``generalises`` as ``{"scenario.n_uavs": [2, 8], ...}``; a choice actor's file without the
    key serves any number of devices (its UAVs as trained), an mlp actor's only its own."""
    decl = config.get(GENERALISES)
    if decl is None:
        return {'n_devices': None} if actor_kind(config) == 'choice' else {}
    out: dict[str, tuple[int, int] | None] = {}
    ok = isinstance(decl, dict) and actor_kind(config) == 'choice'
    for name, span in (decl.items() if ok else ()):
        group, _, key = str(name).partition('.')
        if group != 'scenario' or key not in SIZES:
            ok = False
            break
        if span is None:
            out[key] = None
        elif isinstance(span, list) and len(span) == 2 and \
                all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in span) \
                and span[0] <= span[1]:
            out[key] = (span[0], span[1])
        else:
            ok = False
            break
    if not ok:
        raise UserError(f'policy config: {GENERALISES} must map scenario.n_uavs / '
                        f'scenario.n_devices of a choice actor to [low, high] (integers >= 1) '
                        f'or null, got {decl!r}')
    return out


def generalises_entry(spans: dict[str, tuple[int, int] | None]) -> dict[str, Any]:
    """The ``generalises`` entry of a policy config for ``{size key: range or None}``."""
    return {GENERALISES: {f'scenario.{k}': None if v is None else [int(v[0]), int(v[1])]
                          for k, v in spans.items()}}


def _outside(span: tuple[int, int] | None, value: int) -> bool:
    return span is not None and not span[0] <= value <= span[1]


def scenario_mismatch(config: dict[str, Any], params: Any) -> list[str]:
    """What differs between a policy's recorded scenario and ``params``, one phrase per item.

    A size the policy generalises over (:func:`generalised`) is compared with its range, not
    with the recorded value, and the digest is that of ``params`` with the recorded sizes."""
    rec = config['scenario']
    s = params.scenario
    spans = generalised(config)
    out = []
    for key in SIZES:
        mine = int(getattr(s, key))
        if key in spans:
            if _outside(spans[key], mine):
                lo, hi = spans[key]
                out.append(f'{key} {mine} (parameters) is outside the {lo}..{hi} the policy '
                           f'was trained over')
        elif int(rec[key]) != mine:
            out.append(f'{key} {rec[key]} (policy) vs {mine} (parameters)')
    if [float(v) for v in rec['area']] != [float(v) for v in s.area]:
        out.append(f'area {list(rec["area"])} (policy) vs {list(s.area)} (parameters)')
    sizes = {k: int(rec[k]) for k in spans if int(rec[k]) != int(getattr(s, k))}
    digest = (params.replace(scenario=sizes) if sizes else params).digest()
    if rec['params_digest'] != digest:
        out.append(f'params digest {rec["params_digest"]} (policy) vs {digest} (parameters)')
    return out


def training_params(config: dict[str, Any]) -> dict[str, Any] | None:
    """Every parameter of the scenario a policy was trained for (``Params.to_dict()``): as its
    config records them, or, for a policy written before it did, read from its ``params_file``
    when that file still has the recorded digest; None when neither is there."""
    rec = config.get('scenario', {})
    if isinstance(config.get(SCENARIO_PARAMS), dict):
        return config[SCENARIO_PARAMS]
    name = config.get('params_file')
    if not isinstance(name, str) or not name:
        return None
    from uav_wet.params import load_params
    from uav_wet.paths import REPO
    path = Path(name) if Path(name).is_absolute() else REPO / name
    try:
        params = load_params(str(path))
        spans = generalised(config)
        if spans:
            params = params.replace(scenario={k: int(rec[k]) for k in spans})
    except (OSError, UserError, ValueError, KeyError, TypeError):
        return None
    return params.to_dict() if params.digest() == rec.get('params_digest') else None


def parameter_changes(config: dict[str, Any], params: Any) -> list[str]:
    """Each parameter of ``params`` that differs from the policy's scenario, as
    ``group.key: <policy's> -> <these>`` (a size the policy generalises over is one only outside
    its range); where the policy records no parameters, what :func:`scenario_mismatch` can
    tell."""
    base = training_params(config)
    if base is None:
        return [f'{d} (the policy records no parameters to compare one by one)'
                for d in scenario_mismatch(config, params)]
    from uav_wet.params import Params

    spans = generalised(config)
    defaults = Params().to_dict()  # a group the policy's record predates has its defaults
    out = []
    for group, values in params.to_dict().items():
        for key, value in values.items():
            if group == 'scenario' and key in spans and not _outside(spans[key], value):
                continue
            old = base.get(group, defaults[group]).get(key)
            if group == 'scenario' and key in spans:  # outside the range trained over
                lo, hi = spans[key]
                out.append(f'{group}.{key}: {old!r} -> {value!r} (trained over {lo}..{hi})')
            elif old != value:
                out.append(f'{group}.{key}: {old!r} -> {value!r}')
    return out


def load_policy(path: str | Path, params: Any, strict: bool = True,
                allow_change: bool = False) -> MagrlPolicy:
    """A policy for ``params``'s scenario. Refuses (``UserError``) one trained for other U, I
    (except those it generalises over, within their ranges: :func:`generalised`) or area; with
    ``strict`` (the default) also one whose parameter digest differs. ``allow_change``
    (``uav-wet evaluate --allow-scenario-change``) takes any scenario whose inputs the actor can
    read (a choice actor reads any U and I, an mlp actor only its own); the policy's
    ``scenario_changes`` then names each parameter that differs."""
    config, arrays, w_path = read_policy(path)
    diff = scenario_mismatch(config, params)
    if not strict:
        diff = [d for d in diff if not d.startswith('params digest')]
    if allow_change:
        changes = parameter_changes(config, params) if diff else []
        rec, s = config['scenario'], params.scenario
        sized = [] if actor_kind(config) == 'choice' else \
            [('n_uavs', s.n_uavs), ('n_devices', s.n_devices)]
        fixed = [f'{k} {rec[k]} (policy) vs {v} (parameters)' for k, v in sized
                 if int(rec[k]) != v]
        if fixed:
            raise UserError(f'policy {str(path)!r} cannot run outside its scenario here: its '
                            f'actor\'s inputs are sized for {"; ".join(fixed)}')
        policy = MagrlPolicy(deployed_actor(config, arrays, str(w_path)))
        policy.scenario_changes = changes
        return policy
    if diff:
        if any(d.startswith('params digest') for d in diff) and training_params(config):
            named = parameter_changes(config, params)  # the digest's parameters, one by one
            more = f' and {len(named) - 8} more' if len(named) > 8 else ''
            diff.append(f'the parameters that differ, policy -> these: '
                        f'{", ".join(named[:8])}{more}')
        raise UserError(f'policy {str(path)!r} was trained for a different scenario: '
                        f'{"; ".join(diff)}')
    return MagrlPolicy(deployed_actor(config, arrays, str(w_path)))


# -- policy files -------------------------------------------------------------------------------
def read_policy(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray], Path]:
    """Config, weights (numpy arrays by state_dict name) and the weights' path of a policy folder
    (``policy.json`` + ``actor.safetensors``), its ``policy.json`` or its safetensors file alone
    (whose metadata repeats the config). Anything unreadable, weights that are not finite or not
those of the config's ``tensors_sha256``, is a :class:`UserError`."""
    path = Path(path)
    if path.is_dir():
        cfg_path, w_path = path / CONFIG, path / WEIGHTS
    elif path.suffix == '.json':
        cfg_path, w_path = path, None
    elif path.suffix == '.safetensors':
        cfg_path, w_path = None, path
    else:
        raise UserError(f'policy {str(path)!r} is neither a policy folder nor a policy.json or '
                        f'.safetensors file')
    config = None
    if cfg_path is not None:
        try:
            config = json.loads(cfg_path.read_text())
        except OSError as exc:
            raise UserError(f'cannot read policy config {str(cfg_path)!r}: '
                            f'{exc.strerror}') from None
        except json.JSONDecodeError as exc:
            raise UserError(f'policy config {str(cfg_path)!r} is not valid JSON: {exc.msg} '
                            f'at line {exc.lineno}') from None
        if not isinstance(config, dict):
            raise UserError(f'{str(path)!r} is not a uav-wet policy (format {FORMAT!r} '
                            'expected)')
        if w_path is None:
            w_path = cfg_path.parent / str(config.get('weights', WEIGHTS))
    try:
        arrays = load_file(w_path)
        if config is None:
            with safe_open(w_path, 'np') as f:
                meta = f.metadata() or {}
            if 'config' not in meta:
                raise UserError(f'policy weights {str(w_path)!r} carry no config; pass the '
                                f'policy folder or its {CONFIG}')
            config = json.loads(meta['config'])
    except FileNotFoundError:
        raise UserError(f'policy weights {str(w_path)!r} do not exist') from None
    except (SafetensorError, OSError) as exc:
        raise UserError(f'cannot read policy weights {str(w_path)!r}: {exc}') from None
    if not isinstance(config, dict) or config.get('format') != FORMAT:
        raise UserError(f'{str(path)!r} is not a uav-wet policy (format {FORMAT!r} expected)')
    if config.get('version') != VERSION:
        raise UserError(f'policy {str(path)!r} has format version {config.get("version")}; '
                        f'this uav-wet reads version {VERSION}')
    check_tensors(config, arrays, str(w_path))
    return config, arrays, w_path


def load_numpy_actor(path: str | Path) -> NumpyActor:
    """The actor of a policy folder or file, with its recorded config (no scenario check; see
    :func:`uav_wet.act.policy_files.load_policy` for that)."""
    config, arrays, w_path = read_policy(path)
    return NumpyActor.from_arrays(config, arrays, str(w_path))


__all__ = ['CONFIG', 'FORMAT', 'GENERALISES', 'MagrlPolicy', 'SIZES', 'VERSION', 'WEIGHTS',
           'actor_kind', 'agent_policy_config', 'config_of', 'deployed_actor', 'generalised',
           'generalises_entry', 'load_numpy_actor', 'load_policy', 'read_policy',
           'scenario_mismatch', 'write_policy_files']
