"""Torch modules of the device-choice actor and its critics (training only; deployment runs
:class:`uav_wet.act.choice_actor.ChoiceActor` in numpy on the same weights)."""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import nn

from uav_wet.act.choice_actor import forward, network_shapes


class ChoiceNet(nn.Module):
    """One choice network (:func:`uav_wet.act.choice_actor.forward` on torch tensors).

    ``out_per_token`` 2 gives the actor's option logits and the critics' per-option values
    (WET off, on per target); 1 gives one value per target (the V-networks take their
    maximum). Linear weights start as ``nn.Linear``'s (uniform
    +-1/sqrt(fan_in)), the output layers 100x smaller so that the first policy is near uniform.
    """

    def __init__(self, hidden: int = 64, out_per_token: int = 2, norm: bool = False):
        super().__init__()
        self.hidden = hidden
        self.out_per_token = out_per_token
        self.shapes = network_shapes(hidden, out_per_token, norm)
        self.params = nn.ParameterDict()
        for name, shape in self.shapes.items():
            key = name.replace('.', '_')
            if name.startswith('ln'):
                value = torch.ones(shape) if name.endswith('.g') else torch.zeros(shape)
            else:
                fan_in = shape[0] if len(shape) == 2 else self._fan_in(name)
                bound = 1.0 / math.sqrt(fan_in)
                if name.startswith(('head2', 'loit2')):
                    bound *= 0.01
                value = torch.empty(shape).uniform_(-bound, bound)
            self.params[key] = nn.Parameter(value)

    def _fan_in(self, name: str) -> int:
        return self.shapes[name.replace('.b', '.w')][0]

    def weights(self) -> dict[str, torch.Tensor]:
        return {name: self.params[name.replace('.', '_')] for name in self.shapes}

    def forward(self, tok: torch.Tensor, ctx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(per-option outputs (..., K), pooled embedding (..., hidden))."""
        return forward(self.weights(), tok, ctx, torch)

    def arrays(self) -> dict[str, np.ndarray]:
        """Weights as float32 numpy arrays under their dotted names (policy files); copies,
        not views of the training weights."""
        return {name: np.array(p.detach().cpu().float().numpy(), order='C', copy=True)
                for name, p in self.weights().items()}

    def load_arrays(self, arrays: dict[str, Any]) -> None:
        with torch.no_grad():
            for name, p in self.weights().items():
                p.copy_(torch.as_tensor(np.asarray(arrays[name]), dtype=p.dtype))


__all__ = ['ChoiceNet']
