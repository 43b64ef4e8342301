"""Policy files: a trained actor of every UAV that loads without unpickling anything.

A policy is a folder holding ``actor.safetensors`` (the actor's weights; its metadata repeats the
JSON config, so the file alone suffices) and ``policy.json``, which records the scenario it was
trained for (U, I, area, T and the parameter file's digest), the actor (``actor.kind``: ``mlp``,
the paper's stacked ``Actor_L`` with its input ``obs``, or ``choice``, the device-choice actor of
:mod:`uav_wet.marl.choice` with its constants under ``choice``), the network sizes, the method,
recipe, seed, command and training time.

* :func:`load_policy` (``uav-wet evaluate`` and the ROS 2 agent node): the policy interface
  ``reset(n_envs)`` / ``act(obs, device_xy, t) -> action`` over the numpy actor
  (:func:`deployed_actor`: :class:`~uav_wet.marl.inference.NumpyActor`, deterministic actions
  tanh(mean), or :class:`~uav_wet.marl.choice.ChoiceActor`, the best option); a scenario that
  differs from the recorded one is a :class:`~uav_wet.errors.UserError` naming what differs
  (a choice actor serves any number of devices).
* :func:`save_agent_policy` (training), :func:`save_policy` and :func:`load_actor` (the torch
  mlp ``Actor``, tests).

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
from uav_wet.marl.checksum import CHECKSUM, tensors_digest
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
    """Write ``folder/actor.safetensors`` and ``folder/policy.json`` of an mlp ``Actor``
    atomically (each file is written to a temporary name and renamed). ``info`` must hold
    ``params_digest`` and may hold ``method``, ``seed``, ``command``, ``training_time_s`` and
    anything else JSON-able."""
    return write_policy_files(folder, policy_config(actor, obs_config, info), actor_arrays(actor))


def save_agent_policy(folder: str | Path, agent: Any, params: Any,
                      info: dict[str, Any]) -> Path:
    """The policy files of a learner's actor (:class:`~uav_wet.marl.magrl.Magrl` or
    :class:`~uav_wet.marl.choice_learner.ChoiceMagrl`) for the scenario ``params``."""
    return write_policy_files(folder, agent_policy_config(agent, params, info),
                              agent.policy_arrays())


def write_policy_files(folder: str | Path, config: dict[str, Any],
                       arrays: dict[str, np.ndarray]) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    config = {**config, CHECKSUM: tensors_digest(arrays)}  # verified by read_policy
    text = json.dumps(config, indent=2, sort_keys=False) + '\n'
    _atomic(folder / WEIGHTS, lambda p: save_file(arrays, p, metadata={'config': text}))
    _atomic(folder / CONFIG, lambda p: Path(p).write_text(text))
    return folder


def actor_arrays(actor: Actor) -> dict[str, np.ndarray]:
    """The actor's state_dict as contiguous float32 numpy arrays (what a policy file holds);
    copies, not views of the training weights."""
    return {k: np.array(v.detach().cpu().float().numpy(), order='C', copy=True)
            for k, v in actor.state_dict().items()}


def _config(parts: dict[str, Any], scenario: dict[str, Any],
            info: dict[str, Any]) -> dict[str, Any]:
    return {'format': FORMAT, 'version': VERSION, 'weights': WEIGHTS,
            'scenario': {**scenario, 'params_digest': info['params_digest']}, **parts,
            **{k: v for k, v in info.items() if k != 'params_digest'}}


def policy_config(actor: Actor, obs_config: ObsConfig, info: dict[str, Any]) -> dict[str, Any]:
    """The JSON config of an mlp actor's policy file (see :func:`save_policy` for ``info``)."""
    return _config({'obs': obs_config.to_dict(), 'actor': actor.config()},
                   {'n_uavs': obs_config.n_uavs, 'n_devices': obs_config.n_devices,
                    'area': list(obs_config.area), 'n_slots': obs_config.n_slots}, info)


def agent_policy_config(agent: Any, params: Any, info: dict[str, Any]) -> dict[str, Any]:
    """The JSON config of a learner's actor for the scenario ``params``."""
    s = params.scenario
    return _config(agent.policy_parts(),
                   {'n_uavs': s.n_uavs, 'n_devices': s.n_devices,
                    'area': [float(v) for v in s.area], 'n_slots': s.n_slots}, info)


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


def actor_kind(config: dict[str, Any]) -> str:
    """``mlp`` (the paper's Actor_L) or ``choice`` (the device-choice actor)."""
    actor = config.get('actor')
    return str(actor.get('kind', 'mlp')) if isinstance(actor, dict) else 'mlp'


def deployed_actor(config: dict[str, Any], arrays: dict[str, np.ndarray],
                   where: str = 'policy') -> Any:
    """The numpy actor of a policy config and its arrays: :class:`NumpyActor` or
    :class:`~uav_wet.marl.choice.ChoiceActor` (no torch)."""
    kind = actor_kind(config)
    if kind == 'choice':
        from uav_wet.marl.choice import ChoiceActor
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

    def reset(self, n_envs: int) -> None:
        """Start ``n_envs`` episodes (the actor keeps no per-episode state)."""

    def act(self, obs: np.ndarray, device_xy: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Actions (n, U, 3) for observations (n, U, 2I+3), the device map ``device_xy``
        (n, I, 2) and the slot ``t`` (n,) (read by the choice actor)."""
        if self.kind == 'choice':
            return self.actor.act(obs, device_xy, t)
        return self.actor.act(obs, device_xy)


def scenario_mismatch(config: dict[str, Any], params: Any) -> list[str]:
    """What differs between a policy's recorded scenario and ``params``, one phrase per item.

    A choice actor serves any number of devices: for it the device count is not compared, and
    the digest is that of ``params`` with the recorded device count."""
    rec = config['scenario']
    s = params.scenario
    choice = actor_kind(config) == 'choice'
    out = []
    for key, mine in (('n_uavs', s.n_uavs), ('n_devices', s.n_devices)):
        if key == 'n_devices' and choice:
            continue
        if int(rec[key]) != mine:
            out.append(f'{key} {rec[key]} (policy) vs {mine} (parameters)')
    if [float(v) for v in rec['area']] != [float(v) for v in s.area]:
        out.append(f'area {list(rec["area"])} (policy) vs {list(s.area)} (parameters)')
    digest = params.digest()
    if choice and int(rec['n_devices']) != s.n_devices:
        digest = params.replace(scenario={'n_devices': int(rec['n_devices'])}).digest()
    if rec['params_digest'] != digest:
        out.append(f'params digest {rec["params_digest"]} (policy) vs {digest} (parameters)')
    return out


def load_policy(path: str | Path, params: Any, strict: bool = True) -> MagrlPolicy:
    """A policy for ``params``'s scenario. Refuses (``UserError``) one trained for other U, I
    (except a choice actor, which serves any I) or area; with ``strict`` (the default) also one
    whose parameter digest differs."""
    config, arrays, w_path = read_policy(path)
    diff = scenario_mismatch(config, params)
    if not strict:
        diff = [d for d in diff if not d.startswith('params digest')]
    if diff:
        raise UserError(f'policy {str(path)!r} was trained for a different scenario: '
                        f'{"; ".join(diff)}')
    return MagrlPolicy(deployed_actor(config, arrays, str(w_path)))


__all__ = ['LoadedActor', 'MagrlPolicy', 'actor_arrays', 'actor_kind', 'agent_policy_config',
           'deployed_actor', 'load_actor', 'load_policy', 'policy_config', 'save_agent_policy',
           'save_policy', 'scenario_mismatch', 'write_policy_files']
