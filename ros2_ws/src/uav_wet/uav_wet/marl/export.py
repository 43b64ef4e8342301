"""Policy files of what training holds: the torch actors written as policy files
(:func:`save_agent_policy`, :func:`save_policy` for the paper's mlp ``Actor``) and a policy's mlp
actor loaded back into torch (:func:`load_actor`: tests, ``--init-policy``). The files
themselves, and loading them for deployment without torch: :mod:`uav_wet.act.policy_files`."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from uav_wet.act.mlp_actor import ObsConfig
from uav_wet.act.policy_files import (
    agent_policy_config,
    config_of,
    read_policy,
    write_policy_files,
)
from uav_wet.errors import UserError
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


def actor_arrays(actor: Actor) -> dict[str, np.ndarray]:
    """The actor's state_dict as contiguous float32 numpy arrays (what a policy file holds);
    copies, not views of the training weights."""
    return {k: np.array(v.detach().cpu().float().numpy(), order='C', copy=True)
            for k, v in actor.state_dict().items()}


def policy_config(actor: Actor, obs_config: ObsConfig, info: dict[str, Any]) -> dict[str, Any]:
    """The JSON config of an mlp actor's policy file (see :func:`save_policy` for ``info``)."""
    return config_of({'obs': obs_config.to_dict(), 'actor': actor.config()},
                   {'n_uavs': obs_config.n_uavs, 'n_devices': obs_config.n_devices,
                    'area': list(obs_config.area), 'n_slots': obs_config.n_slots}, info)


def _build_actor(config: dict[str, Any], arrays: dict[str, np.ndarray], where: str) -> Actor:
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
    run :class:`~uav_wet.act.mlp_actor.NumpyActor`)."""

    actor: Actor
    obs_config: ObsConfig
    config: dict[str, Any]


def load_actor(path: str | Path) -> LoadedActor:
    """The torch actor of a policy folder or file, with its recorded config (no scenario
    check)."""
    config, arrays, w_path = read_policy(path)
    obs_config = ObsConfig.from_dict(config['obs'])
    return LoadedActor(_build_actor(config, arrays, str(w_path)), obs_config, config)


__all__ = ['LoadedActor', 'actor_arrays', 'load_actor', 'policy_config', 'save_agent_policy',
           'save_policy']
