"""Versioned actor weights as one byte string: what the central controller broadcasts to the UAV
agents while it trains, and what they load without torch.

The bytes are a safetensors file (the same layout as a policy's ``actor.safetensors``: the
stacked ``Actor_L`` state_dict, float32) whose metadata holds

* ``config``: the policy config JSON (scenario, actor input, network sizes), exactly what
  ``policy.json`` of a saved policy would hold, so an agent checks the scenario the same way;
* ``version``: the weight version, a positive integer that grows with every broadcast of one
  training run, also across controller restarts (:mod:`uav_wet_ros.central_controller`);
* ``run``: a random id of the training run (a fresh run may start again at version 1);
* ``explore``: ``uniform`` while the learner is still in its warm-up (``learning_starts``:
  agents draw uniform random normalised actions, as ``uav-wet train`` does) or ``actor`` (sample
  from the actor).

Nothing is unpickled: safetensors holds only arrays and strings. A broadcast is untrusted input:
:func:`decode_weights` refuses (``UserError``) anything over :data:`MAX_BYTES`, malformed
metadata, a config that is no JSON object, and non-finite weights.
"""
from __future__ import annotations

from dataclasses import dataclass
import json
from typing import Any

import numpy as np
from safetensors import SafetensorError
from safetensors.numpy import load, save

from uav_wet.act.checksum import non_finite
from uav_wet.errors import UserError

EXPLORE = ('uniform', 'actor')
MAX_BYTES = 64 * 2**20  # the shipped actors are < 1 MB; a broadcast over this is refused


@dataclass(frozen=True)
class ActorWeights:
    """A decoded broadcast."""

    config: dict[str, Any]
    arrays: dict[str, np.ndarray]
    version: int
    run: int
    explore: str


def encode_weights(config: dict[str, Any], arrays: dict[str, np.ndarray], version: int,
                   run: int, explore: str = 'actor') -> bytes:
    """The broadcast bytes of an actor (see the module docstring)."""
    if explore not in EXPLORE:
        raise ValueError(f'explore {explore!r} is not allowed; allowed: {", ".join(EXPLORE)}')
    meta = {'config': json.dumps(config, sort_keys=True), 'version': str(int(version)),
            'run': str(int(run)), 'explore': explore}
    return save({k: np.ascontiguousarray(v, np.float32) for k, v in arrays.items()}, meta)


def decode_weights(data: bytes) -> ActorWeights:
    """The :class:`ActorWeights` of broadcast bytes; anything else is a :class:`UserError`."""
    if len(data) > MAX_BYTES:
        raise UserError(f'actor-weights message of {len(data)} bytes refused (at most '
                        f'{MAX_BYTES})')
    data = bytes(data)
    try:
        n = int.from_bytes(data[:8], 'little')
        header = json.loads(data[8:8 + n])
        meta = header.get('__metadata__') or {}
        arrays = load(data)
        config = json.loads(meta['config'])
        version, run, explore = int(meta['version']), int(meta['run']), meta['explore']
    except (SafetensorError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise UserError(f'not an actor-weights message ({type(exc).__name__}: {exc})') from None
    if explore not in EXPLORE or version < 0 or not isinstance(config, dict):
        raise UserError(f'actor-weights message with bad metadata (version {version}, explore '
                        f'{explore!r})')
    bad = non_finite(arrays)
    if bad:
        raise UserError(f'actor-weights message v{version} refused: non-finite or non-float '
                        f'weights in {", ".join(bad[:3])}')
    return ActorWeights(config, arrays, version, run, explore)


__all__ = ['ActorWeights', 'EXPLORE', 'MAX_BYTES', 'decode_weights', 'encode_weights']
