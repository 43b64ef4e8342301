"""The learner of a training run, shared by ``uav-wet train`` and the ROS 2 central controller.

:func:`build_learner` checks an :class:`~uav_wet.marl.train.Args` and builds, in one fixed
order (so a seed gives the same networks everywhere), the scenario parameters (the evaluation
ones and the training-reward ones), the actor input, the :class:`~uav_wet.marl.magrl.Magrl`
networks with their update, the replay buffer and the exploration generator. Both collectors
(VecEnv in :func:`uav_wet.marl.train.train`, the ROS 2 experience stream in
:mod:`uav_wet_ros.central_controller`) then run the same arithmetic: :meth:`Learner.add`
(training reward with the optional shaping, into the buffer), :meth:`Learner.owed` (how many
updates the experience so far asks for) and ``agent.update(buffer.sample(batch_size))``,
:meth:`Learner.evaluate` and :meth:`Learner.write_policy`.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
import math
from pathlib import Path
from typing import Any, TYPE_CHECKING

import numpy as np

from uav_wet.errors import UserError

if TYPE_CHECKING:
    from uav_wet.marl.buffer import ReplayBuffer
    from uav_wet.marl.magrl import Magrl, Method
    from uav_wet.marl.networks import ObsConfig
    from uav_wet.marl.train import Args
    from uav_wet.params import Params

# Settings that may change when a run is resumed (they do not alter what is computed).
RESUMABLE = {'episodes', 'resume', 'max_minutes', 'progress', 'tensorboard', 'threads', 'out'}


def check_args(args: Args) -> None:
    """Every check of the settings that needs no file (a :class:`UserError` naming the flag)."""
    from uav_wet.marl.magrl import METHODS
    from uav_wet.marl.networks import OBS_MODES, SPEED_MAPS

    if args.method not in METHODS:
        raise UserError(f'unknown method {args.method!r}; allowed: {", ".join(METHODS)}')
    if args.obs_mode not in OBS_MODES:
        raise UserError(f'unknown obs_mode {args.obs_mode!r}; allowed: {", ".join(OBS_MODES)}')
    if args.shaping_k < 0 or args.shaping_charge < 0:
        raise UserError(f'--shaping-k and --shaping-charge must be >= 0, got {args.shaping_k} and '
                        f'{args.shaping_charge}')
    if not (args.shaping_gamma == -1.0 or 0.0 <= args.shaping_gamma <= 1.0):
        raise UserError(f'--shaping-gamma must be -1 (use --gamma) or in [0, 1], got '
                        f'{args.shaping_gamma}')
    if args.speed_map not in SPEED_MAPS:
        raise UserError(f'unknown speed_map {args.speed_map!r}; allowed: '
                        f'{", ".join(SPEED_MAPS)}')
    for name in ('episodes', 'n_envs', 'batch_size', 'buffer_size', 'width', 'depth',
                 'att_dim', 'global_hidden', 'eval_episodes'):
        if getattr(args, name) < 1:
            raise UserError(f'--{name.replace("_", "-")} must be >= 1, got '
                            f'{getattr(args, name)}')
    if not 0.0 < args.epsilon <= 1.0:
        raise UserError(f'--epsilon must be in (0, 1], got {args.epsilon}')
    if not 0.0 <= args.tau < 1.0:
        raise UserError(f'--tau must be in [0, 1), got {args.tau}')
    if args.updates_per_step < 0 or not math.isfinite(args.updates_per_step):
        raise UserError(f'--updates-per-step must be a number >= 0, got {args.updates_per_step}')


def training_params(params: Params, args: Args, method: Method) -> Params:
    """The parameters of the training reward: the method's (``use_hoe``) and the re-weighting
    flags; policies are recorded against ``params`` as given, in which they are evaluated."""
    reward: dict[str, Any] = {} if method.use_hoe else {'use_hoe': False}
    if args.train_xi0 >= 0:
        reward['xi0'] = args.train_xi0
    if args.train_xi2 >= 0:
        reward['xi2'] = args.train_xi2
    return params.replace(reward=reward) if reward else params


def shaping_potential(obs: np.ndarray, device_xy: np.ndarray, params: Any, k: float,
                      c: float) -> np.ndarray:
    """Potential Phi_u (n, U) of the training-only reward shaping F = g Phi(s') - Phi(s).

    Phi_u = -k (number of unsatisfied devices + c * summed relative deficit
    max(1 - B_i / B^thr, 0) + distance from UAV u to its nearest unsatisfied device / area
    diagonal), from raw local states ``obs`` (n, U, 2I+3) and ``device_xy`` (n, I, 2) m. The count
    term outweighs the jump of the distance term when a device is satisfied, so satisfying one
    never lowers Phi; Phi = 0 once every device is satisfied. With g = gamma this is
    potential-based shaping (Ng, Harada & Russell 1999), which leaves the optimal policy of the
    paper's reward unchanged; the evaluation reward and statistics are never shaped.
    """
    s = params.scenario
    n_dev, thr = s.n_devices, params.energy.device_threshold
    b = obs[:, 0, 2 + n_dev:2 + 2 * n_dev]  # (n, I) device batteries, the same for every UAV
    unsat = b < thr
    deficit = np.clip(1.0 - b / thr, 0.0, 1.0).sum(axis=-1)[:, None]
    d = np.linalg.norm(device_xy[:, None, :, :] - obs[:, :, None, 0:2], axis=-1)  # (n, U, I)
    d = np.where(unsat[:, None, :], d, np.inf).min(axis=-1)
    d = np.where(np.isfinite(d), d, 0.0)
    return -k * (unsat.sum(axis=-1)[:, None] + c * deficit + d / math.hypot(*s.area))


@dataclass
class Learner:
    """Everything of a training run but its collector (see the module docstring)."""

    args: Args
    method: Method
    params: Params  # the scenario as given: evaluation, policy files
    env_params: Params  # the training reward's (what the collector's environments must use)
    eval_params: Params  # params, or its use_hoe = false form for the -hoe methods
    obs_config: ObsConfig
    agent: Magrl
    buffer: ReplayBuffer
    explore_rng: np.random.Generator
    env_seed: int  # seed of train()'s VecEnv
    eval_seeds: list[int]
    command: str | None = None

    # -- experience ------------------------------------------------------------------------------
    @property
    def shaping(self) -> bool:
        return self.args.shaping_k > 0

    @property
    def shaping_g(self) -> float:
        """g of the shaping term: gamma for -1 (policy-invariant), else as given."""
        a = self.args
        return a.gamma if a.shaping_gamma < 0 else a.shaping_gamma

    def potential(self, obs: np.ndarray, device_xy: np.ndarray) -> np.ndarray:
        return shaping_potential(obs, device_xy, self.params, self.args.shaping_k,
                                 self.args.shaping_charge)

    def shaped(self, reward: np.ndarray, phi: np.ndarray | None,
               phi_next: np.ndarray | None) -> np.ndarray:
        """The training reward: r + g Phi(s') - Phi(s) with shaping, else r unchanged."""
        if not self.shaping:
            return reward
        return reward + self.shaping_g * phi_next - phi

    def add(self, obs: np.ndarray, a_norm: np.ndarray, reward: np.ndarray,
            next_obs: np.ndarray, z: np.ndarray, next_z: np.ndarray, terminated: np.ndarray,
            truncated: np.ndarray, device_xy: np.ndarray) -> None:
        """Store n transitions (n first), the reward shaped here when shaping is on (the
        potentials from the stored states, as :func:`uav_wet.marl.train.train` computes them)."""
        if self.shaping:
            reward = self.shaped(reward, self.potential(obs, device_xy),
                                 self.potential(next_obs, device_xy))
        self.buffer.add(obs, a_norm, reward, next_obs, z, next_z, terminated, truncated,
                        device_xy)

    def uniform_action(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Warm-up actions (before ``learning_starts``): uniform normalised ones and their
        environment form, ``(env (n, U, 3), normalised (n, U, 3))``."""
        import torch

        a_norm = self.explore_rng.uniform(-1.0, 1.0, (n, self.obs_config.n_uavs, 3))
        return self.agent.actor.to_env(torch.from_numpy(a_norm)).numpy(), a_norm

    def updates_per_transition(self) -> float:
        """``uav-wet train`` makes ``updates_per_step`` updates per vector step of ``n_envs``
        transitions; a stream of single transitions owes this many per transition."""
        return self.args.updates_per_step / self.args.n_envs

    # -- evaluation and policy files -------------------------------------------------------------
    def evaluate(self) -> dict[str, float]:
        """Deterministic evaluation on the run's evaluation seeds (``evaluate_agent``)."""
        from uav_wet.marl.train import evaluate_agent
        return evaluate_agent(self.agent, self.eval_params, self.eval_seeds)

    def policy_info(self) -> dict[str, Any]:
        a = self.args
        return {'params_digest': self.params.digest(),
                'train_params_digest': self.env_params.digest(), 'method': a.method,
                'seed': a.seed, 'command': self.command, 'params_file': a.params,
                'hyperparameters': {k: v for k, v in asdict(a).items() if k not in RESUMABLE}}

    def write_policy(self, folder: Path, iteration: int, episodes: int, updates: int,
                     train_s: float, ev: dict[str, float] | None) -> None:
        from uav_wet.marl.policy import save_policy
        save_policy(folder, self.agent.actor, self.obs_config,
                    {**self.policy_info(), 'iterations': iteration, 'episodes': episodes,
                     'updates': updates, 'training_time_s': round(train_s, 1), 'eval': ev,
                     'eval_seeds': [self.eval_seeds[0], self.eval_seeds[-1]]})

    def actor_message_parts(self, updates: int) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """The policy config (recording ``updates``) and the actor's arrays, as a broadcast
        carries them."""
        from uav_wet.marl.policy import actor_arrays, policy_config
        info = {**self.policy_info(), 'updates': updates}
        return policy_config(self.agent.actor, self.obs_config, info), \
            actor_arrays(self.agent.actor)


def build_learner(args: Args, command: str | None = None,
                  params: Params | None = None) -> Learner:
    """Check ``args`` and build the learner (seeded by ``args.seed``; see the module
    docstring) for the scenario ``params``, by default the file ``args.params``. The fixed
    order: torch's seed, the networks, the buffer, the exploration generator; the collector's
    environment seed is spawned alongside."""
    import torch

    from uav_wet.marl.buffer import ReplayBuffer
    from uav_wet.marl.magrl import Magrl, MagrlConfig, METHODS
    from uav_wet.marl.networks import ObsConfig
    from uav_wet.params import load_params

    check_args(args)
    if args.device.startswith('cuda') and not torch.cuda.is_available():
        raise UserError(f'--device {args.device}: CUDA is not available here')
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    method = METHODS[args.method]
    params = load_params(args.params) if params is None else params
    env_params = training_params(params, args, method)
    eval_params = params if method.use_hoe else params.replace(reward={'use_hoe': False})
    s = params.scenario

    seeds = np.random.SeedSequence(args.seed).spawn(3)
    torch.manual_seed(args.seed)
    obs_cfg = ObsConfig.from_params(params, args.obs_mode, args.near_scale)
    mcfg = MagrlConfig(gamma=args.gamma, epsilon=args.epsilon, tau=args.tau, lr=args.lr,
                       actor_lr=args.actor_lr, alpha_lr=args.alpha_lr,
                       init_alpha=args.init_alpha, target_entropy=args.target_entropy,
                       width=args.width, depth=args.depth, att_dim=args.att_dim,
                       global_hidden=args.global_hidden, global_training=method.global_training,
                       heading_scale=args.heading_scale, speed_map=args.speed_map)
    agent = Magrl(obs_cfg, mcfg, s.max_speed, args.device)
    buffer = ReplayBuffer(args.buffer_size, s.n_uavs, s.n_devices,
                          seed=int(seeds[0].generate_state(1)[0]))
    explore_rng = np.random.default_rng(seeds[1])
    env_seed = int(seeds[2].generate_state(1)[0])
    eval_seeds = list(range(args.eval_seed, args.eval_seed + args.eval_episodes))
    return Learner(args, method, params, env_params, eval_params, obs_cfg, agent, buffer,
                   explore_rng, env_seed, eval_seeds, command)


__all__ = ['Learner', 'RESUMABLE', 'build_learner', 'check_args', 'shaping_potential',
           'training_params']
