"""Preallocated replay buffer D of Algorithm 1: (o, a, r, o', Z, Z') plus what learning needs.

Raw local states are stored (the features are computed at sampling time, so one buffer serves any
``obs_mode``), together with the episode's device positions (constant within an episode, needed by
``obs_mode='device_xy'``) and the ``terminated`` / ``truncated`` flags kept apart: targets
bootstrap through truncation (the time limit T) and stop only at termination.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch

from uav_wet.sim.model import ObsLayout


class Batch(NamedTuple):
    """A sampled mini-batch D_k, environment-sample dimension first (float32 torch tensors)."""

    obs: torch.Tensor  # (B, U, M) raw o[t]
    action: torch.Tensor  # (B, U, 3) normalised a[t] in [-1, 1]
    reward: torch.Tensor  # (B, U) r[t]
    next_obs: torch.Tensor  # (B, U, M) raw o[t+1] (the finished episode's last one at the end)
    z: torch.Tensor  # (B, U, U) Z[t]
    next_z: torch.Tensor  # (B, U, U) Z[t+1]
    terminated: torch.Tensor  # (B,) 1.0 where o[t+1] is terminal (never in this model)
    truncated: torch.Tensor  # (B,) 1.0 where the time limit ended the episode at t+1
    device_xy: torch.Tensor  # (B, I, 2) m
    option: torch.Tensor  # (B, U) the choice actor's option of a[t] (-1: an mlp actor's action)
    t: torch.Tensor  # (B,) slot index of o[t]
    demo: torch.Tensor  # (B,) 1.0 where the sample comes from the demonstration buffer


_FIELDS = Batch._fields[:-1]  # stored; ``demo`` is set by the sampler


class ReplayBuffer:
    """A ring buffer of ``capacity`` joint transitions of U UAVs and I devices."""

    def __init__(self, capacity: int, n_uavs: int, n_devices: int, seed: int | None = None):
        if capacity < 1:
            raise ValueError(f'replay capacity must be >= 1, got {capacity}')
        self.capacity = capacity
        m = ObsLayout(n_devices).dim
        u, i = n_uavs, n_devices
        f32 = np.float32
        self.data = {
            'obs': np.zeros((capacity, u, m), f32),
            'action': np.zeros((capacity, u, 3), f32),
            'reward': np.zeros((capacity, u), f32),
            'next_obs': np.zeros((capacity, u, m), f32),
            'z': np.zeros((capacity, u, u), f32),
            'next_z': np.zeros((capacity, u, u), f32),
            'terminated': np.zeros(capacity, f32),
            'truncated': np.zeros(capacity, f32),
            'device_xy': np.zeros((capacity, i, 2), f32),
            'option': np.full((capacity, u), -1.0, f32),
            't': np.zeros(capacity, f32),
        }
        self.pos = 0
        self.size = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, action: np.ndarray, reward: np.ndarray, next_obs: np.ndarray,
            z: np.ndarray, next_z: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
            device_xy: np.ndarray, option: np.ndarray | None = None,
            t: np.ndarray | None = None) -> None:
        """Store a batch of n transitions (one per environment), arrays with n first;
        ``option`` (n, U) and the slot ``t`` (n,) where the learner needs them."""
        n = len(reward)
        idx = (self.pos + np.arange(n)) % self.capacity
        option = np.full((n, self.data['option'].shape[1]), -1.0) if option is None else option
        t = np.zeros(n) if t is None else t
        for name, value in zip(_FIELDS, (obs, action, reward, next_obs, z, next_z, terminated,
                                         truncated, device_xy, option, t)):
            self.data[name][idx] = value
        self.pos = int((self.pos + n) % self.capacity)
        self.size = int(min(self.size + n, self.capacity))

    def sample(self, batch_size: int) -> Batch:
        """A uniform mini-batch (with replacement) of stored transitions."""
        if self.size == 0:
            raise ValueError('cannot sample from an empty replay buffer')
        idx = self.rng.integers(0, self.size, batch_size)
        return Batch(*(torch.from_numpy(self.data[name][idx]) for name in _FIELDS),
                     torch.zeros(batch_size))

    def state_dict(self) -> dict[str, Any]:
        """The filled part, position and sampler state, as tensors and plain values (a checkpoint
        loads it with ``torch.load(weights_only=True)``)."""
        return {
            'capacity': self.capacity,
            'pos': self.pos,
            'size': self.size,
            'rng': self.rng.bit_generator.state,
            'data': {k: torch.from_numpy(v[:self.size].copy()) for k, v in self.data.items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state['capacity'] != self.capacity:
            raise ValueError(f'replay capacity {state["capacity"]} in the checkpoint differs '
                             f'from {self.capacity}')
        for k, v in state['data'].items():
            if k not in self.data:
                raise ValueError(f'replay field {k} of the checkpoint is unknown')
            arr = v.numpy()
            if arr.shape[1:] != self.data[k].shape[1:]:
                raise ValueError(f'replay field {k} has shape {arr.shape[1:]} in the checkpoint, '
                                 f'expected {self.data[k].shape[1:]}')
            self.data[k][:len(arr)] = arr
        self.pos = int(state['pos'])
        self.size = int(state['size'])
        self.rng.bit_generator.state = state['rng']


def mixed(online: Batch, demo: Batch) -> Batch:
    """One mini-batch of online and demonstration samples (RLPD's symmetric sampling), the
    demonstration rows flagged in ``demo``."""
    flags = torch.cat([torch.zeros(len(online.reward)), torch.ones(len(demo.reward))])
    return Batch(*(torch.cat([a, b]) for a, b in zip(online[:-1], demo[:-1])), flags)


__all__ = ['Batch', 'ReplayBuffer', 'mixed']
