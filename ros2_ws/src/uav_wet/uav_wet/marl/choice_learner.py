"""MAGRL for the device-choice actor (``actor: choice``): the update of Algorithm 1 with a
discrete policy over the options of :mod:`uav_wet.act.options`.

The structure is the paper's: per UAV an actor, twin local Q-networks, a local V-network and its
slow copy, a temperature; at the central controller Q_G, V_G0 and V_G1 with the similarity-
weighted self-attention of eq. (13) over the UAVs, Q_G guiding the local Q targets with epsilon
(eq. 15). What changes with a discrete policy pi(o|s) over K = 2 (I + 1) options (discrete SAC,
Christodoulou 2019) is that the expectations over a' ~ pi are exact sums over the options:

  V_L0 -> sum_o pi(o|s) [Q_min(s, o) - alpha log pi(o|s)]                                 (14)
  Q_Lj -> y = eps (r_u + gamma V_L1(s')) + (1 - eps) Q_G(o, a),  at the stored option         (15)
  pi   -> minimise sum_o pi(o|s) [alpha log pi(o|s) - Q_min(s, o)]                           (16)
  alpha-> minimise alpha (H(pi(.|s)) - H~), H~ = ``choice_entropy`` log K                    (17)
  V_G0 -> Q_G(o, a'), a' one joint sample of the actors                                     (18)
  Q_G  -> r_team + gamma V_G1(o')                                                            (19)

Q_G's tokens are each UAV's pooled device embedding, its context and its action as the
normalised velocity (v / V_max cos phi, v / V_max sin phi) and WET +-1. The local networks are
shared by all UAVs (set inputs, see :mod:`uav_wet.act.choice_actor`); each UAV's transition is a
sample. Optional, each a setting: demonstrations in the batch (``demo`` rows, RLPD), a
behaviour-cloning term on them (``bc_weight``), LayerNorm in the critics (``critic_norm``), a
KL anchor to the actor as RL starts (``kl_weight`` beta, halving every ``kl_half_life`` actor
updates): alpha log pi becomes alpha log pi + beta (log pi - log pi_0) in (14) and (16), the
soft value of KL-regularised RL to a behaviour prior (Tirumala et al. 2022).
All losses are summed and minimised with one backward pass, as :class:`uav_wet.marl.magrl.Magrl`.
"""
from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import torch
from torch import nn

from uav_wet.act.choice_actor import (
    choice_features,
    ChoiceConfig,
    CONTEXT_FEATURES,
    decode,
)
from uav_wet.act.options import all_option_actions, n_options, option_env_action
from uav_wet.marl.buffer import Batch
from uav_wet.marl.choice_nets import ChoiceNet
from uav_wet.marl.magrl import global_losses, gradient_step
from uav_wet.marl.networks import ZAttention


def velocity_action(env: np.ndarray, max_speed: float) -> np.ndarray:
    """The normalised form (..., 3) of environment actions [speed, heading, wet_raw]: velocity
    over V_max and WET +-1 (what Q_G sees of an action)."""
    env = np.asarray(env, dtype=np.float64)
    v = np.clip(env[..., 0] / max_speed, 0.0, 1.0)
    return np.stack([v * np.cos(env[..., 1]), v * np.sin(env[..., 1]),
                     np.where(env[..., 2] >= 0, 1.0, -1.0)], -1).astype(np.float32)


def nearest_option(env_action: np.ndarray, obs: np.ndarray, device_xy: np.ndarray,
                   cfg: ChoiceConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(normalised action (n, U, 3), option (n, U))`` of environment actions a world applied:
    the option whose action it is, or, for an action no option gives (a safe action the world
    substituted), the option nearest to it in velocity, WET first."""
    a_norm = velocity_action(env_action, cfg.options.max_speed)
    acts = velocity_action(all_option_actions(np.asarray(obs)[..., 0:2], device_xy, cfg.options),
                           cfg.options.max_speed)  # (n, U, K, 3)
    d = np.abs(acts[..., 0:2] - a_norm[..., None, 0:2]).sum(-1) + \
        10.0 * (acts[..., 2] != a_norm[..., None, 2])
    return a_norm, np.argmin(d, axis=-1)


class GlobalChoiceCritic(nn.Module):
    """Q_G (with actions) or V_G: per UAV a token [pooled device embedding, context, action],
    the Z-weighted self-attention of eq. (13), then 2 FC layers to one team value."""

    def __init__(self, n_agents: int, hidden: int, att_dim: int, fc_hidden: int,
                 with_action: bool):
        super().__init__()
        self.with_action = with_action
        self.enc = ChoiceNet(hidden, 1)
        token = hidden + CONTEXT_FEATURES + (3 if with_action else 0)
        self.attention = ZAttention(token, att_dim, hidden + CONTEXT_FEATURES)
        self.fc1 = nn.Linear(n_agents * att_dim, fc_hidden)
        self.fc2 = nn.Linear(fc_hidden, 1)

    def forward(self, tok: torch.Tensor, ctx: torch.Tensor, z: torch.Tensor,
                a: torch.Tensor | None = None) -> torch.Tensor:
        _, pooled = self.enc(tok, ctx)  # (B, U, hidden)
        parts = [pooled, ctx] + ([a] if self.with_action else [])
        h = self.attention(torch.cat(parts, dim=-1), z).flatten(1)
        return self.fc2(torch.relu(self.fc1(h))).squeeze(-1)


class ChoiceMagrl(nn.Module):
    """All networks of MAGRL with the choice actor, their optimiser and the update."""

    kind = 'choice'

    def __init__(self, cfg: ChoiceConfig, args: Any, global_training: bool,
                 device: str | torch.device = 'cpu'):
        super().__init__()
        self.cfg = cfg
        self.args = args
        self.device = torch.device(device)
        h = args.critic_hidden
        u = cfg.n_uavs
        self.actor_net = ChoiceNet(args.choice_hidden, 2)
        self.q = nn.ModuleList([ChoiceNet(h, 2, args.critic_norm) for _ in range(2)])
        self.v = ChoiceNet(h, 1, args.critic_norm)
        self.v_target = copy.deepcopy(self.v).requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(args.init_alpha)))
        self.register_buffer('n_updates', torch.zeros((), dtype=torch.long))
        if args.kl_weight > 0:  # pi_0: the actor when it starts to learn by RL (see update)
            self.prior_net = copy.deepcopy(self.actor_net).requires_grad_(False)
            self.register_buffer('prior_set', torch.zeros((), dtype=torch.bool))
        self.global_training = global_training
        self.epsilon = args.epsilon if global_training else 1.0
        if global_training:
            self.gq = GlobalChoiceCritic(u, h, args.att_dim, args.global_hidden, True)
            self.gv = GlobalChoiceCritic(u, h, args.att_dim, args.global_hidden, False)
            self.gv_target = copy.deepcopy(self.gv).requires_grad_(False)
        self.to(self.device)
        groups = [
            {'params': list(self.actor_net.parameters()), 'lr': args.actor_lr},
            {'params': [*self.q.parameters(), *self.v.parameters()], 'lr': args.lr},
            {'params': [self.log_alpha], 'lr': args.alpha_lr},
        ]
        if global_training:
            groups.append({'params': [*self.gq.parameters(), *self.gv.parameters()],
                           'lr': args.lr})
        self.optimizer = torch.optim.Adam(groups)
        self._targets = list(self.v_target.parameters())
        self._online = list(self.v.parameters())
        if global_training:
            self._targets += list(self.gv_target.parameters())
            self._online += list(self.gv.parameters())

    # -- features and acting ------------------------------------------------------------------
    def features(self, obs: Any, device_xy: Any, t: Any) -> tuple[torch.Tensor, torch.Tensor]:
        tok, ctx = choice_features(_np(obs), _np(device_xy), _np(t), self.cfg)
        return (torch.from_numpy(tok).to(self.device), torch.from_numpy(ctx).to(self.device))

    @torch.no_grad()
    def act(self, obs: np.ndarray, device_xy: np.ndarray, t: np.ndarray,
            deterministic: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(env action (n, U, 3), normalised action (n, U, 3), option (n, U))``; sampled
        options draw from torch's global generator (seeded by the learner)."""
        tok, ctx = self.features(obs, device_xy, t)
        logits = self.actor_net(tok, ctx)[0]
        # Deterministic decisions decode the team's scores as deployed (``cfg.decode``);
        # exploration samples every UAV's option on its own, as the ROS 2 agents do.
        option = decode(logits.cpu().numpy(), self.cfg.decode) if deterministic else \
            _sample(logits).cpu().numpy()
        env = option_env_action(option, np.asarray(obs)[..., 0:2], device_xy, self.cfg.options)
        return env, velocity_action(env, self.cfg.options.max_speed), option

    def uniform_options(self, rng: np.random.Generator, obs: np.ndarray,
                        device_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Warm-up actions: uniformly drawn options."""
        n, u = np.asarray(obs).shape[:2]
        option = rng.integers(0, n_options(np.asarray(device_xy).shape[1]), (n, u))
        env = option_env_action(option, np.asarray(obs)[..., 0:2], device_xy, self.cfg.options)
        return env, velocity_action(env, self.cfg.options.max_speed), option

    # -- the update ---------------------------------------------------------------------------
    def update(self, batch: Batch) -> dict[str, torch.Tensor]:
        """One gradient step of every network on ``batch`` and the soft updates."""
        a = self.args
        obs = batch.obs.numpy()
        dev = batch.device_xy.numpy()
        t = batch.t.numpy()
        tok, ctx = self.features(obs, dev, t)
        tok2, ctx2 = self.features(batch.next_obs.numpy(), dev, t + 1.0)
        b = Batch(*(x.to(self.device) for x in batch))
        option = b.option.long()  # (B, U)
        not_term = (1.0 - b.terminated)[:, None]
        k = n_options(dev.shape[1])
        stats: dict[str, torch.Tensor] = {}
        losses = []

        warm = int(self.n_updates) < a.actor_warmup  # critics first (``actor_warmup``)
        logits = self.actor_net(tok, ctx)[0]  # (B, U, K)
        logp = torch.log_softmax(logits, -1)
        p = logp.exp()
        q_all = torch.stack([q(tok, ctx)[0] for q in self.q])  # (2, B, U, K)
        q_min = q_all.min(dim=0).values.detach()
        alpha = self.log_alpha.exp()
        alpha_d = alpha.detach()
        penalty = alpha_d * logp  # per option: what the soft value charges for choosing it
        if a.kl_weight > 0 and not warm:  # (while the actor waits, pi is pi_0: no term)
            if not bool(self.prior_set):  # the actor starts to move: pi_0 is it, as it is now
                self.prior_net.load_state_dict(self.actor_net.state_dict())
                self.prior_set.fill_(True)
            beta = self.kl_beta()
            with torch.no_grad():
                logp0 = torch.log_softmax(self.prior_net(tok, ctx)[0], -1)
            penalty = penalty + beta * (logp - logp0)
            stats['kl_prior'] = (p * (logp - logp0)).sum(-1).mean().detach()
            stats['kl_beta'] = torch.tensor(beta)

        v_target = (p * (q_min - penalty)).sum(-1).detach()  # (14)
        v = self.v(tok, ctx)[0].max(dim=-1).values
        v_loss = 0.5 * (v - v_target).pow(2).mean()

        qg_sa = None
        if self.global_training:
            qg_sa = self.gq(tok, ctx, b.z, b.action)  # Q_G(o_k, a_k), (B,)
        with torch.no_grad():
            y = b.reward + a.gamma * not_term * self.v_target(tok2, ctx2)[0].max(dim=-1).values
            if qg_sa is not None:
                y = self.epsilon * y + (1.0 - self.epsilon) * qg_sa.detach()[:, None]  # (15)
        q_sa = q_all.gather(-1, option[None, ..., None].expand(2, -1, -1, 1)).squeeze(-1)
        q_loss = 0.5 * (q_sa - y[None]).pow(2).mean(dim=(1, 2)).sum()
        if a.cql_weight > 0:  # CQL(H): push down every option's value, up the batch's
            gap = (torch.logsumexp(q_all, dim=-1) - q_sa).mean(dim=(1, 2)).sum()
            q_loss = q_loss + a.cql_weight * gap
            stats['cql_gap'] = gap.detach() / 2

        actor_loss = (p * (penalty - q_min)).sum(-1).mean()  # (16)
        entropy = -(p * logp).sum(-1)
        target = a.choice_entropy * math.log(k)
        alpha_loss = (alpha * (entropy.detach() - target)).mean()  # (17)
        losses += [v_loss, q_loss]
        if not warm:
            losses += [actor_loss, alpha_loss]
        self.n_updates += 1
        if a.bc_weight > 0 and not warm:
            demo = b.demo > 0.5
            if bool(demo.any()):
                bc = nn.functional.cross_entropy(logits[demo].reshape(-1, k),
                                                 option[demo].reshape(-1))
                losses.append(a.bc_weight * bc)
                stats['bc_loss'] = bc.detach()

        if self.global_training:
            with torch.no_grad():
                sampled = _sample(logits)  # a' ~ pi, one joint sample
                acts = all_option_actions(obs[..., 0:2], dev, self.cfg.options)
                norm = torch.from_numpy(velocity_action(acts, self.cfg.options.max_speed))
                a_pi = norm.to(self.device).gather(
                    2, sampled[..., None, None].expand(-1, -1, 1, 3)).squeeze(2)
                vg_target = self.gq(tok, ctx, b.z, a_pi)  # (18)
                r_team = b.reward.mean(dim=1)
                qg_target = r_team + a.gamma * not_term[:, 0] * self.gv_target(tok2, ctx2,
                                                                                b.next_z)
            global_losses(self.gv(tok, ctx, b.z), vg_target, qg_sa, qg_target, losses, stats)

        gradient_step(self.optimizer, losses, self._targets, self._online, a.tau)
        stats.update({'v_loss': v_loss.detach(), 'q_loss': q_loss.detach(),
                      'actor_loss': actor_loss.detach(), 'alpha_loss': alpha_loss.detach(),
                      'alpha': alpha_d, 'entropy': entropy.detach().mean(),
                      'q_mean': q_sa.detach().mean()})
        return stats

    def kl_beta(self) -> float:
        """The anchor's weight now: ``kl_weight`` until pi_0 is set (the actor waits), then
        halving every ``kl_half_life`` updates of the actor (0: constant)."""
        a = self.args
        if a.kl_half_life <= 0 or not bool(self.prior_set):
            return float(a.kl_weight)
        moved = max(int(self.n_updates) - max(int(a.actor_warmup), 0), 0)
        return float(a.kl_weight) * 0.5 ** (moved / a.kl_half_life)

    def imitation_step(self, tok: torch.Tensor, ctx: torch.Tensor, label: torch.Tensor,
                       optimizer: torch.optim.Optimizer) -> tuple[float, float]:
        """One cross-entropy step of the actor toward the demonstrator's options (DAgger).
        Returns ``(loss, accuracy)``."""
        logits = self.actor_net(tok, ctx)[0]
        k = logits.shape[-1]
        loss = nn.functional.cross_entropy(logits.reshape(-1, k), label.reshape(-1))
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        acc = (logits.detach().argmax(-1) == label).float().mean()
        return float(loss.detach()), float(acc)

    # -- files --------------------------------------------------------------------------------
    def policy_arrays(self) -> dict[str, np.ndarray]:
        return self.actor_net.arrays()

    def policy_parts(self) -> dict[str, Any]:
        """What a policy config records of the actor."""
        return {'actor': {'kind': 'choice', 'hidden': self.actor_net.hidden,
                          'n_agents': self.cfg.n_uavs},
                'choice': self.cfg.to_dict()}

    def load_actor_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        self.actor_net.load_arrays(arrays)

    def checkpoint_state(self) -> dict[str, Any]:
        return {'nets': self.state_dict(), 'optimizer': self.optimizer.state_dict()}

    def load_checkpoint_state(self, state: dict[str, Any]) -> None:
        self.load_state_dict(state['nets'])
        self.optimizer.load_state_dict(state['optimizer'])


def _np(x: Any) -> np.ndarray:
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)


def _sample(logits: torch.Tensor) -> torch.Tensor:
    """Options drawn from softmax(logits) (Gumbel-max with torch's global generator)."""
    u = torch.rand(logits.shape, device=logits.device).clamp_(1e-12, 1.0 - 1e-7)
    return (logits - torch.log(-torch.log(u))).argmax(-1)


__all__ = ['ChoiceMagrl', 'GlobalChoiceCritic', 'nearest_option', 'velocity_action']
