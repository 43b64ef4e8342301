"""Policy files: a trained ``Actor_L`` of every UAV that loads without unpickling anything.

A policy is a folder holding ``actor.safetensors`` (the stacked actor's state_dict; its metadata
repeats the JSON config, so the file alone suffices) and ``policy.json``, which records the
scenario it was trained for (U, I, area, T and the parameter file's digest), the actor input
(``obs_mode`` and its scales), the network sizes, the method, seed, command and training time.

* :func:`load_policy` (``uav-wet evaluate`` and the ROS 2 agent node): the policy interface
  ``reset(n_envs)`` / ``act(obs, state) -> action`` over the numpy actor
  :class:`~uav_wet.marl.inference.NumpyActor` (deterministic actions tanh(mean); ``.actor``
  also acts for one UAV); a scenario that differs from the recorded one is a
  :class:`~uav_wet.errors.UserError` naming what differs.
* :func:`save_policy` and :func:`load_actor` (training, tests): the torch ``Actor`` module.

Importing this module, and everything :func:`load_policy` does, needs no torch (the agent
process never loads it); torch is imported inside :func:`save_policy` and :func:`load_actor`.
"""
from __future__ import annotations

from dataclasses import dataclass
import json
from pathlib import Path
from typing import Any, TYPE_CHECKING

import numpy as np
from safetensors.numpy import save_file

from uav_wet.errors import UserError
from uav_wet.fileio import atomic_write
from uav_wet.marl.inference import (
    CONFIG,
    FORMAT,
    NumpyActor,
    ObsConfig,
    read_policy,
    VERSION,
    WEIGHTS,
)

if TYPE_CHECKING:
    from uav_wet.marl.networks import Actor


def save_policy(folder: str | Path, actor: Actor, obs_config: ObsConfig,
                info: dict[str, Any]) -> Path:
    """Write ``folder/actor.safetensors`` and ``folder/policy.json`` atomically (each file is
    written to a temporary name and renamed). ``info`` must hold ``params_digest`` and may hold
    ``method``, ``seed``, ``command``, ``training_time_s`` and anything else JSON-able."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    config = policy_config(actor, obs_config, info)
    text = json.dumps(config, indent=2, sort_keys=False) + '\n'
    arrays = actor_arrays(actor)
    _atomic(folder / WEIGHTS, lambda p: save_file(arrays, p, metadata={'config': text}))
    _atomic(folder / CONFIG, lambda p: Path(p).write_text(text))
    return folder


def actor_arrays(actor: Actor) -> dict[str, np.ndarray]:
    """The actor's state_dict as contiguous float32 numpy arrays (what a policy file holds)."""
    return {k: np.ascontiguousarray(v.detach().cpu().float().numpy())
            for k, v in actor.state_dict().items()}


def policy_config(actor: Actor, obs_config: ObsConfig, info: dict[str, Any]) -> dict[str, Any]:
    """The JSON config of a policy file (see :func:`save_policy` for ``info``)."""
    return {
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


def _atomic(path: Path, write: Any) -> None:
    atomic_write(path, write, 0o644)  # mkstemp's 0600 would hide shipped policies from others


def _build_actor(config: dict[str, Any], arrays: dict[str, np.ndarray], where: str) -> Actor:
    import torch

    from uav_wet.marl.networks import Actor

    a = config['actor']
    actor = Actor(int(a['n_agents']), int(a['in_features']), tuple(int(h) for h in a['hidden']),
                  float(a['max_speed']), float(a.get('heading_scale', 1.0)),
                  str(a.get('speed_map', 'affine')))
    try:
        actor.load_state_dict({k: torch.from_numpy(v) for k, v in arrays.items()})
    except RuntimeError as exc:
        raise UserError(f'policy {where!r}: weights do not match its config: '
                        f'{str(exc).splitlines()[0]}') from None
    actor.eval()
    actor.requires_grad_(False)
    return actor


@dataclass
class LoadedActor:
    """A policy file's stacked torch actor and its config (training and tests; deployed actors
    run :class:`~uav_wet.marl.inference.NumpyActor`)."""

    actor: Actor
    obs_config: ObsConfig
    config: dict[str, Any]


def load_actor(path: str | Path) -> LoadedActor:
    """The torch actor of a policy folder or file, with its recorded config (no scenario
    check)."""
    config, arrays, w_path = read_policy(path)
    obs_config = ObsConfig.from_dict(config['obs'])
    return LoadedActor(_build_actor(config, arrays, str(w_path)), obs_config, config)


class MagrlPolicy:
    """The policy interface of ``uav-wet evaluate`` over a numpy actor (stateless)."""

    def __init__(self, actor: NumpyActor):
        self.actor = actor
        self.config = actor.config

    def reset(self, n_envs: int) -> None:
        """Start ``n_envs`` episodes (the actor keeps no per-episode state)."""

    def act(self, obs: np.ndarray, state: Any) -> np.ndarray:
        """Actions (n, U, 3) for observations (n, U, 2I+3); ``state.device_xy`` (n, I, 2)."""
        return self.actor.act(obs, state.device_xy)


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
    config, arrays, w_path = read_policy(path)
    diff = scenario_mismatch(config, params)
    if not strict:
        diff = [d for d in diff if not d.startswith('params digest')]
    if diff:
        raise UserError(f'policy {str(path)!r} was trained for a different scenario: '
                        f'{"; ".join(diff)}')
    return MagrlPolicy(NumpyActor.from_arrays(config, arrays, str(w_path)))


__all__ = ['LoadedActor', 'MagrlPolicy', 'actor_arrays', 'load_actor', 'load_policy',
           'policy_config', 'save_policy', 'scenario_mismatch']
