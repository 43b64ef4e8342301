"""Policy files: a trained ``Actor_L`` of every UAV that loads without unpickling anything.

A policy is a folder holding ``actor.safetensors`` (the stacked actor's state_dict; its metadata
repeats the JSON config, so the file alone suffices) and ``policy.json``, which records the
scenario it was trained for (U, I, area, T and the parameter file's digest), the actor input
(``obs_mode`` and its scales), the network sizes, the method, seed, command and training time.

* :func:`load_policy` (``uav-wet evaluate``): the policy interface ``reset(n_envs)`` /
  ``act(obs, state) -> action`` with deterministic actions tanh(mean); a scenario that differs
  from the recorded one is a :class:`~uav_wet.errors.UserError` naming what differs.
* :func:`load_actor` (the ROS 2 agent node): the bare actor and config, with
  ``act_one(k, obs_u, device_xy)`` for a single UAV acting on its own slice of the weights.
"""
from __future__ import annotations

from dataclasses import dataclass
import json
import os
from pathlib import Path
import tempfile
from typing import Any

import numpy as np
from safetensors import safe_open, SafetensorError
from safetensors.torch import load_file, save_file
import torch

from uav_wet.errors import UserError
from uav_wet.marl.networks import Actor, actor_input, ObsConfig

FORMAT = 'uav-wet-policy'
VERSION = 1
WEIGHTS = 'actor.safetensors'
CONFIG = 'policy.json'


def save_policy(folder: str | Path, actor: Actor, obs_config: ObsConfig,
                info: dict[str, Any]) -> Path:
    """Write ``folder/actor.safetensors`` and ``folder/policy.json`` atomically (each file is
    written to a temporary name and renamed). ``info`` must hold ``params_digest`` and may hold
    ``method``, ``seed``, ``command``, ``training_time_s`` and anything else JSON-able."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    config = {
        'format': FORMAT,
        'version': VERSION,
        'weights': WEIGHTS,
        'scenario': {'n_uavs': obs_config.n_uavs, 'n_devices': obs_config.n_devices,
                     'area': list(obs_config.area), 'n_slots': obs_config.n_slots,
                     'params_digest': info['params_digest']},
        'obs': obs_config.to_dict(),
        'actor': actor.config(),
        **{k: v for k, v in info.items() if k != 'params_digest'},
    }
    text = json.dumps(config, indent=2, sort_keys=False) + '\n'
    tensors = {k: v.detach().to('cpu', torch.float32).contiguous()
               for k, v in actor.state_dict().items()}
    _atomic(folder / WEIGHTS, lambda p: save_file(tensors, p, metadata={'config': text}))
    _atomic(folder / CONFIG, lambda p: Path(p).write_text(text))
    return folder


def _atomic(path: Path, write: Any) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.name}.')
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)  # mkstemp's 0600 would hide shipped policies from other users
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _read(path: str | Path) -> tuple[dict[str, Any], dict[str, torch.Tensor], Path]:
    """Config, weights and the weights' path of a policy folder, JSON or safetensors file."""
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
        if w_path is None:
            w_path = cfg_path.parent / str(config.get('weights', WEIGHTS))
    try:
        tensors = load_file(w_path)
        if config is None:
            with safe_open(w_path, 'pt') as f:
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
    return config, tensors, w_path


def _build_actor(config: dict[str, Any], tensors: dict[str, torch.Tensor],
                 where: str) -> Actor:
    a = config['actor']
    actor = Actor(int(a['n_agents']), int(a['in_features']), tuple(int(h) for h in a['hidden']),
                  float(a['max_speed']), float(a.get('heading_scale', 1.0)),
                  str(a.get('speed_map', 'affine')))
    try:
        actor.load_state_dict(tensors)
    except RuntimeError as exc:
        raise UserError(f'policy {where!r}: weights do not match its config: '
                        f'{str(exc).splitlines()[0]}') from None
    actor.eval()
    actor.requires_grad_(False)
    return actor


@dataclass
class LoadedActor:
    """A policy file's stacked actor and its config, for the ROS 2 agent node (one UAV each)."""

    actor: Actor
    obs_config: ObsConfig
    config: dict[str, Any]

    def act_one(self, k: int, obs_u: np.ndarray, device_xy: np.ndarray) -> np.ndarray:
        """UAV ``k``'s deterministic action [speed m/s, heading rad, wet_raw] (3,) from its own
        raw local state ``obs_u`` (2I+3,) and the device positions ``device_xy`` (I, 2) m."""
        if not 0 <= k < self.obs_config.n_uavs:
            raise ValueError(f'UAV index {k} out of range for a {self.obs_config.n_uavs}-UAV '
                             f'policy')
        with torch.inference_mode():
            x = actor_input(np.asarray(obs_u)[None, None], np.asarray(device_xy)[None],
                            self.obs_config)[0]
            a = self.actor.to_env(self.actor.deterministic_member(k, x))
        return a[0].numpy().astype(np.float64)

    def act(self, obs: np.ndarray, device_xy: np.ndarray) -> np.ndarray:
        """Deterministic actions (n, U, 3) for all UAVs of n environments: ``obs`` (n, U, 2I+3),
        ``device_xy`` (n, I, 2) m."""
        with torch.inference_mode():
            x = actor_input(obs, device_xy, self.obs_config).transpose(0, 1)
            a = self.actor.to_env(self.actor.deterministic(x)).transpose(0, 1)
        return a.numpy().astype(np.float64)


def load_actor(path: str | Path) -> LoadedActor:
    """The actor of a policy folder or file, with its recorded config (no scenario check)."""
    config, tensors, w_path = _read(path)
    obs_config = ObsConfig.from_dict(config['obs'])
    return LoadedActor(_build_actor(config, tensors, str(w_path)), obs_config, config)


class MagrlPolicy:
    """The policy interface of ``uav-wet evaluate`` over a loaded actor (stateless)."""

    def __init__(self, loaded: LoadedActor):
        self.loaded = loaded
        self.config = loaded.config

    def reset(self, n_envs: int) -> None:
        """Start ``n_envs`` episodes (the actor keeps no per-episode state)."""

    def act(self, obs: np.ndarray, state: Any) -> np.ndarray:
        """Actions (n, U, 3) for observations (n, U, 2I+3); ``state.device_xy`` (n, I, 2)."""
        return self.loaded.act(obs, state.device_xy)


def scenario_mismatch(config: dict[str, Any], params: Any) -> list[str]:
    """What differs between a policy's recorded scenario and ``params``, one phrase per item."""
    rec = config['scenario']
    s = params.scenario
    out = []
    for key, mine in (('n_uavs', s.n_uavs), ('n_devices', s.n_devices)):
        if int(rec[key]) != mine:
            out.append(f'{key} {rec[key]} (policy) vs {mine} (parameters)')
    if [float(v) for v in rec['area']] != [float(v) for v in s.area]:
        out.append(f'area {list(rec["area"])} (policy) vs {list(s.area)} (parameters)')
    if rec['params_digest'] != params.digest():
        out.append(f'params digest {rec["params_digest"]} (policy) vs {params.digest()} '
                   f'(parameters)')
    return out


def load_policy(path: str | Path, params: Any, strict: bool = True) -> MagrlPolicy:
    """A policy for ``params``'s scenario. Refuses (``UserError``) one trained for other U, I or
    area; with ``strict`` (the default) also one whose parameter digest differs."""
    loaded = load_actor(path)
    diff = scenario_mismatch(loaded.config, params)
    if not strict:
        diff = [d for d in diff if not d.startswith('params digest')]
    if diff:
        raise UserError(f'policy {str(path)!r} was trained for a different scenario: '
                        f'{"; ".join(diff)}')
    return MagrlPolicy(loaded)


__all__ = ['LoadedActor', 'MagrlPolicy', 'load_actor', 'load_policy', 'save_policy',
           'scenario_mismatch']
