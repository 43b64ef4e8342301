"""The learner of a training run, shared by ``uav-wet train`` and the ROS 2 central controller.

:func:`build_learner` checks an :class:`~uav_wet.marl.settings.Args` and builds, in one fixed
order (so a seed gives the same networks everywhere), the scenario parameters (the evaluation
ones and the training-reward ones), the actor's agent (:class:`~uav_wet.marl.magrl.Magrl` for
the paper's mlp actor, :class:`~uav_wet.marl.choice_learner.ChoiceMagrl` for the choice
actor) with its update, the replay buffer, the exploration generator and, with
``demo_episodes``, a buffer of the demonstrator's episodes (RLPD). Both collectors (VecEnv in
:func:`uav_wet.marl.train.train`, the ROS 2 experience stream in
:mod:`uav_wet.marl.stream`) then run the same arithmetic through
:class:`uav_wet.marl.run.TrainingRun`.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace
import math
from pathlib import Path
from typing import Any, TYPE_CHECKING

import numpy as np

from uav_wet.errors import UserError
from uav_wet.marl.settings import RESUMABLE
from uav_wet.sim.model import ObsLayout

if TYPE_CHECKING:
    from uav_wet.marl.buffer import Batch, ReplayBuffer
    from uav_wet.marl.settings import Args, Method
    from uav_wet.params import Params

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
    lay, thr = ObsLayout.of(obs), params.energy.device_threshold
    b = obs[:, 0, lay.device_battery]  # (n, I) device batteries, the same for every UAV
    unsat = b < thr
    deficit = np.clip(1.0 - b / thr, 0.0, 1.0).sum(axis=-1)[:, None]
    d = np.linalg.norm(device_xy[:, None, :, :] - obs[:, :, None, lay.xy], axis=-1)  # (n, U, I)
    d = np.where(unsat[:, None, :], d, np.inf).min(axis=-1)
    d = np.where(np.isfinite(d), d, 0.0)
    return -k * (unsat.sum(axis=-1)[:, None] + c * deficit + d / math.hypot(*s.area))


@dataclass
class Learner:
    """Everything of a training run but its collector and its run folder."""

    args: Args
    method: Method
    params: Params  # the scenario as given: evaluation, policy files
    env_params: Params  # the training reward's (what the collector's environments must use)
    eval_params: Params  # params, or its use_hoe = false form for the -hoe methods
    obs_config: Any  # ObsConfig (mlp actor) or ChoiceConfig (choice actor)
    agent: Any  # Magrl or ChoiceMagrl
    buffer: ReplayBuffer
    explore_rng: np.random.Generator
    env_seed: int  # seed of train()'s VecEnv
    eval_seeds: list[int]
    command: str | None = None
    demo_buffer: ReplayBuffer | None = None
    demo_seed: int = 0  # seed of the demonstrator's episodes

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
            truncated: np.ndarray, device_xy: np.ndarray, option: np.ndarray | None = None,
            t: np.ndarray | None = None, buffer: ReplayBuffer | None = None,
            shaped: bool = False) -> None:
        """Store n transitions (n first) in the replay buffer (or ``buffer``), the reward
        shaped here when shaping is on and it is not ``shaped`` already (the potentials from the
        stored states, as :func:`uav_wet.marl.train.train` computes them)."""
        if self.shaping and not shaped:
            reward = self.shaped(reward, self.potential(obs, device_xy),
                                 self.potential(next_obs, device_xy))
        (self.buffer if buffer is None else buffer).add(
            obs, a_norm, reward, next_obs, z, next_z, terminated, truncated, device_xy, option, t)

    def sample(self) -> Batch:
        """A mini-batch: online samples, and with a demonstration buffer ``demo_ratio`` of it
        from there (RLPD's symmetric sampling at 0.5)."""
        from uav_wet.marl.buffer import mixed

        b = self.args.batch_size
        if self.demo_buffer is None or len(self.demo_buffer) == 0:
            return self.buffer.sample(b)
        k = int(round(b * self.args.demo_ratio))
        return mixed(self.buffer.sample(b - k), self.demo_buffer.sample(k))

    def uniform_action(self, obs: np.ndarray,
                       device_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Warm-up actions (before ``learning_starts``) for n environments: ``(env (n, U, 3),
        normalised (n, U, 3), option (n, U) or None)``; uniform normalised actions for the mlp
        actor, uniform options for the choice actor."""
        if self.args.actor == 'choice':
            return self.agent.uniform_options(self.explore_rng, obs, device_xy)
        import torch

        n = np.asarray(obs).shape[0]
        a_norm = self.explore_rng.uniform(-1.0, 1.0, (n, self.obs_config.n_uavs, 3))
        return self.agent.actor.to_env(torch.from_numpy(a_norm)).numpy(), a_norm, None

    def stored_action(self, env_action: np.ndarray, obs: np.ndarray,
                      device_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """``(normalised action, option or None)`` to store for environment actions a world
        applied (the ROS 2 stream): the mlp actor's inverse action map, or for the choice actor
        the option whose action it is (the nearest one, for a substituted safe action)."""
        if self.args.actor == 'choice':
            from uav_wet.marl.choice_learner import nearest_option
            return nearest_option(env_action, obs, device_xy, self.obs_config)
        from uav_wet.act.mlp_actor import normalised_action
        a = self.agent.actor
        return normalised_action(env_action, a.max_speed, a.heading_scale, a.speed_map), None

    def updates_per_transition(self) -> float:
        """``uav-wet train`` makes ``updates_per_step`` updates per vector step of ``n_envs``
        transitions; a stream of single transitions owes this many per transition."""
        return self.args.updates_per_step / self.args.n_envs

    # -- evaluation and policy files -------------------------------------------------------------
    def deployed_policy(self) -> Any:
        """The current actor as ``uav-wet evaluate`` and the ROS 2 agents run it (numpy)."""
        from uav_wet.act.policy_files import agent_policy_config, deployed_actor, MagrlPolicy

        config = agent_policy_config(self.agent, self.params, self.policy_info())
        return MagrlPolicy(deployed_actor(config, self.agent.policy_arrays(), 'learner'))

    @property
    def team_sizes(self) -> list[tuple[int, int]]:
        """The (U, I) sizes of a curriculum over team sizes (``scenario_sizes``), the file's
        first; empty without one."""
        return curriculum(self.args, self.params) if self.args.extra_scenario_sizes() else []

    def evaluate(self) -> dict[str, float]:
        """Deterministic evaluation of the deployed actor on the run's evaluation seeds, by
        :func:`uav_wet.act.evaluate.evaluate` (the one evaluator); with a curriculum over team
        sizes, every size on the same seeds and their episodes pooled (:func:`pooled`)."""
        from uav_wet.act.evaluate import evaluate

        policy = self.deployed_policy()
        sizes = self.team_sizes
        if not sizes:
            summary = evaluate(self.eval_params, policy, len(self.eval_seeds),
                               self.eval_seeds[0], returns=True)['summary']
            return {k: float(summary[k]) for k in EVAL_KEYS}
        return pooled([evaluate(size_params(self.eval_params, size), policy,
                                len(self.eval_seeds), self.eval_seeds[0], returns=True)
                       for size in sizes], self.params.scenario.n_slots)

    def policy_info(self) -> dict[str, Any]:
        from uav_wet.act.policy_files import generalises_entry

        a = self.args
        sizes = self.team_sizes
        spans = {}
        if sizes:  # the span trained over, per size key
            uavs, devices = zip(*sizes)
            spans = generalises_entry({'n_uavs': (min(uavs), max(uavs)),
                                       'n_devices': (min(devices), max(devices))})
        return {**spans, 'params_digest': self.params.digest(),
                'train_params_digest': self.env_params.digest(), 'method': a.method,
                'recipe': a.recipe, 'seed': a.seed, 'command': self.command,
                'params_file': a.params,
                'hyperparameters': {k: v for k, v in asdict(a).items() if k not in RESUMABLE}}

    def write_policy(self, folder: Path, iteration: int, episodes: int, updates: int,
                     train_s: float, ev: dict[str, float] | None) -> None:
        from uav_wet.marl.export import save_agent_policy
        save_agent_policy(folder, self.agent, self.params,
                          {**self.policy_info(), 'iterations': iteration, 'episodes': episodes,
                           'updates': updates, 'training_time_s': round(train_s, 1), 'eval': ev,
                           'eval_seeds': [self.eval_seeds[0], self.eval_seeds[-1]]})

    def actor_message_parts(self, updates: int) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """The policy config (recording ``updates``) and the actor's arrays, as a broadcast
        carries them."""
        from uav_wet.act.policy_files import agent_policy_config
        info = {**self.policy_info(), 'updates': updates}
        return agent_policy_config(self.agent, self.params, info), self.agent.policy_arrays()


# The evaluation figures of progress.csv (eval_<key>) and of policy files.
EVAL_KEYS = ('all_satisfied_rate', 'battery_constraint_rate', 'h_total_mean', 'hoe_area_mean',
             'return_mean', 'slots_to_all_satisfied_median', 'uav_battery_final_min')


def curriculum(args: Any, params: Any) -> list[tuple[int, int]]:
    """The (U, I) sizes of a run's DAgger rounds, in their cyclic order: the parameter file's,
    then ``device_counts`` (the file's U), then ``scenario_sizes``, each once."""
    s = params.scenario
    out = [(s.n_uavs, s.n_devices)]
    for pair in [(s.n_uavs, c) for c in args.extra_device_counts()] + \
            args.extra_scenario_sizes():
        if pair not in out:
            out.append(pair)
    return out


def size_params(params: Any, size: tuple[int, int]) -> Any:
    """``params`` with ``size`` (U, I) (itself when it has them)."""
    s = params.scenario
    if size == (s.n_uavs, s.n_devices):
        return params
    return params.replace(scenario={'n_uavs': size[0], 'n_devices': size[1]})


def pooled(results: list[dict[str, Any]], n_slots: int) -> dict[str, float]:
    """The EVAL_KEYS summary of the episodes of several evaluations (each the output of
    :func:`uav_wet.act.evaluate.evaluate` with ``returns``) taken as one set: rates and means
    over every episode, the median of slots to all satisfied (T + 1 for an episode that never
    gets there), the smallest final battery."""
    rows = [r for res in results for r in res['episodes']]
    n = [res['summary']['episodes'] for res in results]

    def mean(key: str) -> float:
        return float(sum(res['summary'][key] * k for res, k in zip(results, n)) / sum(n))

    slots = [r['slots_to_all_satisfied'] if r['slots_to_all_satisfied'] is not None
             else n_slots + 1 for r in rows]
    med = float(np.median(slots))
    return {'all_satisfied_rate': mean('all_satisfied_rate'),
            'battery_constraint_rate': mean('battery_constraint_rate'),
            'h_total_mean': mean('h_total_mean'), 'hoe_area_mean': mean('hoe_area_mean'),
            'return_mean': mean('return_mean'), 'slots_to_all_satisfied_median': med,
            'uav_battery_final_min': min(res['summary']['uav_battery_final_min']
                                         for res in results)}


def build_learner(args: Args, command: str | None = None,
                  params: Params | None = None) -> Learner:
    """Check ``args`` and build the learner (seeded by ``args.seed``; see the module
    docstring) for the scenario ``params``, by default the file ``args.params``. The fixed
    order: torch's seed, the networks, the buffer, the exploration generator; the collector's
    environment seed and the demonstrations' seed are spawned alongside."""
    import torch

    from uav_wet.marl.buffer import ReplayBuffer
    from uav_wet.marl.magrl import Magrl
    from uav_wet.marl.networks import ObsConfig
    from uav_wet.params import load_params

    args.check()
    if args.device.startswith('cuda') and not torch.cuda.is_available():
        raise UserError(f'--device {args.device}: CUDA is not available here')
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    method = args.method_spec
    params = load_params(args.params) if params is None else params
    env_params = training_params(params, args, method)
    eval_params = params if method.use_hoe else params.replace(reward={'use_hoe': False})
    s = params.scenario

    seeds = np.random.SeedSequence(args.seed).spawn(4)
    torch.manual_seed(args.seed)
    if args.actor == 'choice':
        from uav_wet.act.choice_actor import ChoiceConfig
        from uav_wet.marl.choice_learner import ChoiceMagrl
        obs_cfg: Any = replace(ChoiceConfig.from_params(params), decode=args.choice_decode)
        agent: Any = ChoiceMagrl(obs_cfg, args, method.global_training, args.device)
    else:
        obs_cfg = ObsConfig.from_params(params, args.obs_mode, args.near_scale)
        agent = Magrl(obs_cfg, args, s.max_speed, args.device,
                      global_training=method.global_training)
    buffer = ReplayBuffer(args.buffer_size, s.n_uavs, s.n_devices,
                          seed=int(seeds[0].generate_state(1)[0]))
    explore_rng = np.random.default_rng(seeds[1])
    env_seed = int(seeds[2].generate_state(1)[0])
    eval_seeds = list(range(args.eval_seed, args.eval_seed + args.eval_episodes))
    demo_seed = int(seeds[3].generate_state(1)[0])
    demo_buffer = None
    if args.demo_episodes > 0:
        demo_buffer = ReplayBuffer(max(args.demo_episodes * s.n_slots, 1), s.n_uavs, s.n_devices,
                                   seed=demo_seed)
    lr = Learner(args, method, params, env_params, eval_params, obs_cfg, agent, buffer,
                 explore_rng, env_seed, eval_seeds, command, demo_buffer, demo_seed)
    if args.init_policy:
        init_actor(lr, args.init_policy)
    return lr


def init_actor(lr: Learner, path: str) -> None:
    """Load the actor of the policy at ``path`` into the learner (same kind and sizes)."""
    from uav_wet.act.policy_files import actor_kind, read_policy

    config, arrays, _ = read_policy(path)
    if actor_kind(config) != lr.args.actor:
        raise UserError(f'--init-policy {path!r} holds a {actor_kind(config)} actor, this run '
                        f'trains a {lr.args.actor} actor')
    want = lr.agent.policy_arrays()
    bad = [k for k in want if k not in arrays or tuple(arrays[k].shape) != want[k].shape]
    bad += [k for k in arrays if k not in want]
    if bad:
        raise UserError(f"--init-policy {path!r}: its actor does not have this run's sizes "
                        f'({", ".join(sorted(bad)[:4])} differ)')
    lr.agent.load_actor_arrays(arrays)


__all__ = ['EVAL_KEYS', 'Learner', 'build_learner', 'curriculum', 'init_actor', 'pooled',
           'shaping_potential', 'size_params', 'training_params']
