"""The MAGRL update of Algorithm 1 (paper Sec. IV-A, eqs. (14)-(19)) and its three ablations.

One code path for the four methods of Sec. V-A, selected by :data:`METHODS`:
``magrl`` (HoE reward, global critic guides the local Q-targets with epsilon = 0.8),
``magrl-hoe`` (the reward without HoE, ``reward.use_hoe = false``), ``magrl-g`` (epsilon = 1, no
global networks trained) and ``magrl-hoe-g`` (both).

Per UAV u, on a mini-batch D_k (local networks stacked over agents, see ``networks.py``):
  V_L0 -> E_{a'~pi}[Q_min(s, a') - alpha log pi(a'|s)]                                   (14)
  Q_Lj -> y = eps (r_u + gamma V_L1(s')) + (1 - eps) Q_G(o, a),  j = 0, 1                 (15)
  pi   -> minimise E[alpha log pi(f(s; noise)|s) - Q_min(s, f(s; noise))]                   (16)
  alpha-> minimise E[-alpha (log pi + H~)], H~ = -3 = -dim(A) (docs/model.md: paper's H~ = |s_u|
          is positive and makes alpha diverge for a squashed 3-D action)                       (17)
  V_L1 <- tau V_L1 + (1 - tau) V_L0, tau = 0.999 as printed (a slow target, docs/model.md)
Central controller:
  V_G0 -> E_{a'~pi}[Q_G(o, a')]                                                              (18)
  Q_G  -> r_team + gamma V_G1(o'),  r_team = mean_u r_u (docs/model.md)                      (19)
  V_G1 <- tau V_G1 + (1 - tau) V_G0

Choices where the paper is silent (the settings are those of
:class:`uav_wet.marl.settings.Args`): Q_G in (15) is evaluated
at the stored joint action (o_k, a_k) of the same sample; the expectations over a' use one
reparameterised sample of every actor; the targets bootstrap through truncation (the time limit)
and stop only at termination (never, in this model). All losses of one step are formed from the
networks as they were before the step and minimised with one backward pass (each loss reaches only
its own network: targets are detached and the actor differentiates through the Q-networks'
weights without training them); Algorithm 1 lists the updates one after the other, which
differs only in that the actor and the V target then see the Q-networks one step later.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import nn

from uav_wet.marl.buffer import Batch
from uav_wet.marl.networks import (
    Actor,
    actor_input,
    GlobalCritic,
    hidden_sizes,
    ObsConfig,
    TwinQ,
    VNet,
)


class LocalNets(nn.Module):
    """The five local networks and the temperature of ``n`` UAVs, stacked."""

    def __init__(self, n: int, in_features: int, hidden: tuple[int, ...], max_speed: float,
                 init_alpha: float, heading_scale: float = 1.0, speed_map: str = 'affine'):
        super().__init__()
        self.actor = Actor(n, in_features, hidden, max_speed, heading_scale, speed_map)
        self.q = TwinQ(n, in_features, hidden)
        self.v = VNet(n, in_features, hidden)
        self.v_target = VNet(n, in_features, hidden)
        self.v_target.load_state_dict(self.v.state_dict())
        self.v_target.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.full((n,), math.log(init_alpha)))


class GlobalNets(nn.Module):
    """Q_G, V_G0 and its slowly tracking copy V_G1 of the central controller."""

    def __init__(self, n_agents: int, in_features: int, att_dim: int, hidden: int):
        super().__init__()
        self.q = GlobalCritic(n_agents, in_features, att_dim, hidden, with_action=True)
        self.v = GlobalCritic(n_agents, in_features, att_dim, hidden, with_action=False)
        self.v_target = GlobalCritic(n_agents, in_features, att_dim, hidden, with_action=False)
        self.v_target.load_state_dict(self.v.state_dict())
        self.v_target.requires_grad_(False)


@torch.no_grad()
def polyak_update(target: list[torch.Tensor], online: list[torch.Tensor], tau: float) -> None:
    """phi_target <- tau phi_target + (1 - tau) phi_online, in place (paper's soft update)."""
    torch._foreach_lerp_(target, online, 1.0 - tau)


def global_losses(vg: torch.Tensor, vg_target: torch.Tensor, qg_sa: torch.Tensor,
                  qg_target: torch.Tensor, losses: list[torch.Tensor],
                  stats: dict[str, torch.Tensor]) -> None:
    """The central controller's losses, eqs. (18) and (19), appended to ``losses``."""
    vg_loss = 0.5 * (vg - vg_target).pow(2).mean()
    qg_loss = 0.5 * (qg_sa - qg_target).pow(2).mean()
    losses += [vg_loss, qg_loss]
    stats['vg_loss'] = vg_loss.detach()
    stats['qg_loss'] = qg_loss.detach()


def gradient_step(optimizer: torch.optim.Optimizer, losses: list[torch.Tensor],
                  targets: list[torch.Tensor], online: list[torch.Tensor], tau: float) -> None:
    """One backward pass over the summed losses, the optimiser step and the soft updates."""
    optimizer.zero_grad(set_to_none=True)
    torch.stack(losses).sum().backward()
    optimizer.step()
    polyak_update(targets, online, tau)


class Magrl(nn.Module):
    """All networks of MAGRL for one scenario, their optimiser and the update of Algorithm 1.

    ``batched=True`` (the implementation) stacks the U agents' local networks into one module;
    ``batched=False`` keeps U separate single-agent modules and loops over them in Python (the
    same networks and losses; only for the speed benchmark).
    """

    kind = 'mlp'

    def __init__(self, obs_config: ObsConfig, config: Any, max_speed: float,
                 device: str | torch.device = 'cpu', batched: bool = True,
                 global_training: bool = True):
        """``config``: the training settings (:class:`uav_wet.marl.settings.Args`: gamma,
        epsilon, tau, the learning rates, init_alpha, target_entropy, width, depth, att_dim,
        global_hidden, heading_scale, speed_map, bc_weight); ``global_training`` false for the -g
        methods."""
        super().__init__()
        self.obs_config = obs_config
        self.config = config
        self.batched = batched
        self.global_training = global_training
        self.device = torch.device(device)
        u = obs_config.n_uavs
        f = obs_config.dim
        hidden = hidden_sizes(config.width, config.depth)
        if batched:
            self.locals = nn.ModuleList([LocalNets(u, f, hidden, max_speed, config.init_alpha,
                                                   config.heading_scale, config.speed_map)])
            self.slices = [slice(0, u)]
        else:
            self.locals = nn.ModuleList(LocalNets(1, f, hidden, max_speed, config.init_alpha,
                                                  config.heading_scale, config.speed_map)
                                        for _ in range(u))
            self.slices = [slice(k, k + 1) for k in range(u)]
        self.glob = GlobalNets(u, f, config.att_dim, config.global_hidden) \
            if global_training else None
        self.epsilon = config.epsilon if global_training else 1.0
        self.to(self.device)
        groups = [
            {'params': [p for ln in self.locals for p in ln.actor.parameters()],
             'lr': config.actor_lr},
            {'params': [p for ln in self.locals for m in (ln.q, ln.v) for p in m.parameters()],
             'lr': config.lr},
            {'params': [ln.log_alpha for ln in self.locals], 'lr': config.alpha_lr},
        ]
        if self.glob is not None:
            groups.append({'params': [*self.glob.q.parameters(), *self.glob.v.parameters()],
                           'lr': config.lr})
        self.optimizer = torch.optim.Adam(groups, fused=True)
        self._targets = [p for ln in self.locals for p in ln.v_target.parameters()]
        self._online = [p for ln in self.locals for p in ln.v.parameters()]
        if self.glob is not None:
            self._targets += list(self.glob.v_target.parameters())
            self._online += list(self.glob.v.parameters())

    @property
    def actor(self) -> Actor:
        """The U-agent actor (batched learner only)."""
        if not self.batched:
            raise RuntimeError('the per-agent benchmark learner has no stacked actor')
        return self.locals[0].actor

    def features(self, obs: Any, device_xy: Any) -> torch.Tensor:
        """Network input (n, U, F) on this learner's device."""
        return actor_input(obs, device_xy, self.obs_config, self.device)

    @torch.no_grad()
    def act(self, obs: np.ndarray, device_xy: np.ndarray, t: Any = None,
            deterministic: bool = False) -> tuple[np.ndarray, np.ndarray, None]:
        """Actions for observations (n, U, M): ``(env_action (n, U, 3), normalised (n, U, 3),
        None)`` (no options; ``t`` unused: the paper's actor sees no clock).

        Stochastic actions draw from torch's global generator (seeded by ``train``).
        """
        x = self.features(obs, device_xy).transpose(0, 1)
        actor = self.actor
        a = actor.deterministic(x) if deterministic else actor.sample(x)[0]
        return (actor.to_env(a).transpose(0, 1).cpu().numpy(),
                a.transpose(0, 1).cpu().numpy(), None)

    def update(self, batch: Batch) -> dict[str, torch.Tensor]:
        """One gradient step of every network on ``batch`` and the soft updates (Algorithm 1,
        lines 10-19). Returns detached scalar statistics (call ``.item()`` only when logging)."""
        cfg = self.config
        b = Batch(*(t.to(self.device, non_blocking=True) for t in batch))
        x = self.features(b.obs, b.device_xy)  # (B, U, F)
        x_next = self.features(b.next_obs, b.device_xy)
        not_term = 1.0 - b.terminated  # bootstrap through truncation
        stats: dict[str, torch.Tensor] = {}
        losses = []

        qg_guide = None
        if self.glob is not None:
            qg_sa = self.glob.q(x, b.z, b.action)  # Q_G(o_k, a_k), (B,)
            qg_guide = qg_sa.detach()

        xl, xl_next = x.transpose(0, 1), x_next.transpose(0, 1)  # (U, B, F)
        al, rl = b.action.transpose(0, 1), b.reward.transpose(0, 1)
        a_pi_parts = []
        for nets, sl in zip(self.locals, self.slices):
            loss, a_pi, st = self._local_losses(nets, xl[sl], al[sl], rl[sl], xl_next[sl],
                                                not_term, qg_guide)
            losses.append(loss)
            a_pi_parts.append(a_pi)
            for k, v in st.items():
                stats[k] = stats[k] + v if k in stats else v
        n_parts = len(self.locals)
        stats = {k: v / n_parts if k in ('alpha', 'entropy', 'q_mean') else v
                 for k, v in stats.items()}

        if getattr(cfg, 'bc_weight', 0.0) > 0 and bool((b.demo > 0.5).any()):
            # Behaviour cloning toward the demonstrator's normalised action (demo rows only).
            demo = b.demo > 0.5
            a_det = torch.cat([nets.actor.deterministic(xl[sl]) for nets, sl in
                               zip(self.locals, self.slices)], dim=0).transpose(0, 1)
            bc = (a_det[demo] - b.action[demo]).pow(2).sum(-1).mean()
            losses.append(cfg.bc_weight * bc)
            stats['bc_loss'] = bc.detach()

        if self.glob is not None:
            a_pi = torch.cat(a_pi_parts, dim=0).transpose(0, 1)  # (B, U, 3)
            with torch.no_grad():
                vg_target = self.glob.q(x, b.z, a_pi)  # E_{a'~pi} Q_G(o, a'), eq. (18)
                r_team = b.reward.mean(dim=1)  # docs/model.md: the team reward is the mean of r_u
                qg_target = r_team + cfg.gamma * not_term * self.glob.v_target(x_next, b.next_z)
            global_losses(self.glob.v(x, b.z), vg_target, qg_sa, qg_target, losses, stats)

        gradient_step(self.optimizer, losses, self._targets, self._online, cfg.tau)
        return stats

    def _local_losses(self, nets: LocalNets, x: torch.Tensor, a: torch.Tensor, r: torch.Tensor,
                      x_next: torch.Tensor, not_term: torch.Tensor,
                      qg_guide: torch.Tensor | None
                      ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """Losses (14)-(17) of the ``n`` UAVs in ``nets``, summed over them (agent-first inputs
        (n, B, ...)); each UAV's networks see only their own loss, since their weights are
        separate. Returns ``(loss, a_pi detached (n, B, 3), stats)``."""
        cfg = self.config
        a_pi, log_pi = nets.actor.sample(x)  # reparameterised a' ~ pi(.|s), (n, B, 3), (n, B)
        alpha = nets.log_alpha.exp()[:, None]  # (n, 1)
        q_pi = nets.q(x, a_pi, detached=True).min(dim=0).values  # Q_min(s, a'), (n, B)
        alpha_d = alpha.detach()

        v_target = (q_pi - alpha_d * log_pi).detach()  # Q_exp of eq. (14)
        v_loss = 0.5 * (nets.v(x) - v_target).pow(2).mean(dim=1).sum()

        with torch.no_grad():
            y = r + cfg.gamma * not_term * nets.v_target(x_next)
            if qg_guide is not None:
                y = self.epsilon * y + (1.0 - self.epsilon) * qg_guide  # eq. (15)
        q = nets.q(x, a)  # (2, n, B)
        q_loss = 0.5 * (q - y).pow(2).mean(dim=2).sum()

        actor_loss = (alpha_d * log_pi - q_pi).mean(dim=1).sum()  # eq. (16)
        alpha_loss = (-alpha * (log_pi.detach() + cfg.target_entropy)).mean(dim=1).sum()  # (17)

        stats = {'v_loss': v_loss.detach(), 'q_loss': q_loss.detach(),
                 'actor_loss': actor_loss.detach(), 'alpha_loss': alpha_loss.detach(),
                 'alpha': alpha_d.mean(), 'entropy': -log_pi.detach().mean(),
                 'q_mean': q.detach().mean()}
        return v_loss + q_loss + actor_loss + alpha_loss, a_pi.detach(), stats

    def policy_arrays(self) -> dict[str, np.ndarray]:
        from uav_wet.marl.export import actor_arrays
        return actor_arrays(self.actor)

    def policy_parts(self) -> dict[str, Any]:
        """What a policy config records of the actor."""
        return {'obs': self.obs_config.to_dict(), 'actor': self.actor.config()}

    def load_actor_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        self.actor.load_state_dict({k: torch.from_numpy(np.asarray(v)) for k, v in
                                    arrays.items()})

    def checkpoint_state(self) -> dict[str, Any]:
        """Networks, targets and optimiser state (tensors and plain values)."""
        return {'nets': self.state_dict(), 'optimizer': self.optimizer.state_dict()}

    def load_checkpoint_state(self, state: dict[str, Any]) -> None:
        self.load_state_dict(state['nets'])
        self.optimizer.load_state_dict(state['optimizer'])


__all__ = ['Magrl', 'global_losses', 'gradient_step', 'polyak_update']
