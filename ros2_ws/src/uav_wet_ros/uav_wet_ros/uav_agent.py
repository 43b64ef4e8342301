"""``uav_agent``: one UAV's decision maker, one process per UAV in namespace ``/uav<k>``.

Subscribes to its own ``observation`` (the tagged local state s_u of slot t) and
``device_positions`` (the episode's device map, which the learned actor needs and s_u lacks),
and publishes ``command`` = ``[run, episode, slot, speed, heading, wet_raw]`` for that slot.

Parameter ``policy``: a trained policy (folder or file of ``uav_wet.act.policy_files``; refused at
start if it was trained for another scenario) or a baseline, ``hover``, ``random`` (seeded by
``seed``), ``greedy``, ``planner`` or ``random_options``. The actor is the numpy actor
``uav-wet evaluate`` runs (no torch in this process), bit for bit its row of the in-process
(1, U) batch, so a lockstep episode over ROS 2 reproduces the in-process one. The choice
actor, greedy and the planner also read ``team_state`` (every UAV's position and battery in
the slot, tagged like the observation; the agent of an mlp actor does not subscribe to it) and
act once it has arrived too; every agent of a greedy or planner team computes the same joint
decision from the same inputs and applies its own row.

Parameter ``mode``: ``eval`` (deterministic actions, the default) or ``train`` (sample
from the actor, and follow the central controller's versioned actor broadcasts on
``/training/actor``; ``policy`` then defaults to ``controller``, which waits for the first
broadcast before it acts). With ``policy: controller`` in ``eval`` mode the agent acts
deterministically with the latest broadcast. The version acted with is published on
``policy_version`` (std_msgs/Int64, latched; 0 = the policy file) whenever it changes.
"""
from __future__ import annotations

from functools import partial
from pathlib import Path
import re
import sys
import time

import numpy as np
from rclpy.lifecycle import LifecycleNode
from std_msgs.msg import Float64MultiArray, Int64, UInt8MultiArray

from uav_wet.act.baselines import BASELINES
from uav_wet.act.weights import MAX_BYTES
from uav_wet.errors import UserError
from uav_wet.fileio import write_json
from uav_wet.params import Params
from uav_wet.sim.model import ObsLayout
from uav_wet_ros import health, node
from uav_wet_ros import parameters as prm
from uav_wet_ros.wire import arrays
from uav_wet_ros.wire import topics as itf
from uav_wet_ros.wire.decode import tagged_bound
from uav_wet_ros.wire.subscriptions import AVAILABLE as ORIGIN_AVAILABLE
from uav_wet_ros.wire.subscriptions import NOT_AVAILABLE
from uav_wet_ros.wire.trust import subscribe_trusted

AGENT_BASELINES = BASELINES  # every baseline of uav-wet evaluate
TEAM_BASELINES = ('greedy', 'planner')  # these read the team's positions and batteries
AGENT_MODES = ('eval', 'train')
CONTROLLER = 'controller'  # policy: the central controller's actor broadcasts


class ActorDecider:
    """A trained actor: UAV ``k``'s action from its state, the device map, the slot and (for
    the choice actor) the team's positions.

    The numpy actor of ``uav-wet evaluate`` (:func:`uav_wet.act.policy_files.deployed_actor`: the
    paper's mlp ``NumpyActor`` or the device-choice ``ChoiceActor``; this process never imports
    torch), acting for this UAV alone: in evaluation mode the deterministic action, the same
    bits as row k of the in-process (1, U) batch of one episode; in training mode a sample of
    the actor (the mlp actor's squashed Gaussian, the choice actor's option distribution) or,
    while the controller's learner warms up, a uniform one, drawn from a generator seeded by
    (``seed``, k).

    The actor comes from a policy file (version 0) and/or the controller's broadcasts
    (:meth:`set_weights`); it is swapped between two decisions, never during one.
    """

    def __init__(self, path: str, params: Params, k: int, explore: bool = False,
                 seed: int = 0, max_step: int = 1000):
        self.params, self.k, self.explore = params, k, explore
        self.actor = None
        self.version, self.run, self.mode = 0, 0, 'actor'
        self.max_step = max_step
        self.rng = np.random.default_rng([seed, k])
        if path:
            from uav_wet.act.policy_files import load_policy
            self.actor = load_policy(path, params).actor  # UserError on another scenario

    @property
    def ready(self) -> bool:
        return self.actor is not None

    @property
    def needs_team(self) -> bool:
        """The choice actor reads the other UAVs' positions (``team_state``)."""
        return hasattr(self.actor, 'choose')

    def set_weights(self, data: bytes) -> int:
        """Take a broadcast (:mod:`uav_wet.act.weights`); returns its version. Refuses
        (UserError) a malformed one, weights for another scenario, and a version more than
        ``max_step`` ahead of the one of the same training run in use; ignores (returns the
        current version) an older version of that run."""
        from uav_wet.act.policy_files import deployed_actor, scenario_mismatch
        from uav_wet.act.weights import decode_weights

        w = decode_weights(data)
        try:
            diff = scenario_mismatch(w.config, self.params)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise UserError(f'actor weights v{w.version}: bad scenario in the config '
                            f'({type(exc).__name__}: {exc})') from None
        if diff:
            raise UserError(f'actor weights v{w.version} are for another scenario: '
                            f'{"; ".join(diff)}')
        if w.run == self.run and w.version <= self.version:
            return self.version
        if w.run == self.run and w.version > self.version + self.max_step:
            raise UserError(f'actor weights v{w.version} refused: more than max_version_step '
                            f'= {self.max_step} versions ahead of v{self.version} of this run')
        actor = deployed_actor(w.config, w.arrays, f'broadcast v{w.version}')
        self.actor, self.version, self.run, self.mode = actor, w.version, w.run, w.explore
        return w.version

    def reset(self) -> None:
        """The actor keeps no per-episode state."""

    def __call__(self, obs_u: np.ndarray, device_xy: np.ndarray, t: int,
                 team: np.ndarray | None) -> np.ndarray:
        if self.needs_team:
            return self._choose(obs_u, device_xy, t, team)
        if not self.explore:
            return self.actor.act_one(self.k, obs_u, device_xy)
        if self.mode == 'uniform':
            return self.actor.to_env(self.rng.uniform(-1.0, 1.0, 3)).astype(np.float64)
        return self.actor.sample_one(self.k, obs_u, device_xy, self.rng)[0]

    def _choose(self, obs_u: np.ndarray, device_xy: np.ndarray, t: int,
                team: np.ndarray) -> np.ndarray:
        from uav_wet.act.options import n_options, option_env_action

        if not self.explore:
            return self.actor.act_one(self.k, obs_u, team, device_xy, t)
        if self.mode == 'uniform':  # the learner's warm-up: uniform options, as train draws
            option = self.rng.integers(0, n_options(device_xy.shape[0]))
            return option_env_action(np.array([[option]]), obs_u[None, None, 0:2],
                                     device_xy[None], self.actor.cfg.options,
                                     np.array([self.k]), team.shape[0])[0, 0]
        return self.actor.sample_one(self.k, obs_u, team, device_xy, t, self.rng)[0]


class BaselineDecider:
    """A baseline of ``uav_wet.act.baselines`` (hover, random, greedy, planner), asked for all
    U UAVs of one environment built from what this agent receives (its s_u, the device map, the
    team's positions and batteries, the slot): the inputs ``uav-wet evaluate`` hands the
    baseline, so row k is the same action bit for bit (the random stream and greedy's and the
    planner's plans included: every agent computes the same joint decision)."""

    ready = True  # acts from the start (the actor decider waits for its first weights)

    def __init__(self, name: str, params: Params, k: int, seed: int):
        from uav_wet.act.baselines import make_baseline
        self.policy = make_baseline(name, params, seed)
        self.needs_team = name in TEAM_BASELINES
        self.k, self.n_uavs, self.n_devices = k, params.scenario.n_uavs, params.scenario.n_devices

    def reset(self) -> None:
        self.policy.reset(1)

    def __call__(self, obs_u: np.ndarray, device_xy: np.ndarray, t: int,
                 team: np.ndarray | None) -> np.ndarray:
        lay = ObsLayout(self.n_devices)
        obs = np.repeat(obs_u[None, None], self.n_uavs, axis=1)
        if team is not None:
            obs[0, :, lay.xy] = team[:, 0:2]
            obs[0, :, lay.uav_battery] = team[:, 2]
        action = self.policy.act(obs, device_xy[None], np.array([t]))
        return np.asarray(action, dtype=np.float64)[0, self.k]


def uav_index(namespace: str, given: int, n_uavs: int) -> int:
    """k from the namespace ``/.../uav<k>`` unless given (>= 0); checked against U."""
    if given < 0:
        m = re.search(r'(?:^|/)uav(\d+)$', namespace)
        if m is None:
            raise UserError(f'cannot tell which UAV this is from namespace {namespace!r}: start '
                            'it in /uav<k> (--ros-args -r __ns:=/uav0) or set uav_index')
        given = int(m.group(1))
    if not 0 <= given < n_uavs:
        raise UserError(f'UAV index {given} is out of range: the scenario has {n_uavs} UAVs '
                        f'(0..{n_uavs - 1})')
    return given


class UavAgent(node.Managed, LifecycleNode):
    """The agent node; see the module docstring."""
    EVENTS_EXECUTOR = True  # rclpy's C++ executor: about half the CPU per callback of Python's

    def __init__(self):
        super().__init__('uav_agent', **prm.NODE_OPTIONS)
        self.managed_init()

    def configure(self) -> None:
        """Parameters, the policy (refused here if it is for another scenario) and the
        endpoints; decisions start with :meth:`activate`."""
        self.params = prm.declare_model_params(self)
        d = partial(prm.declare, self)
        policy = d('policy', '', "trained policy path, controller (the controller's "
                   f'broadcasts), or a baseline: {", ".join(AGENT_BASELINES)}')
        self.mode = d('mode', 'eval', 'eval (deterministic actions) or train (sample from the '
                      "actor; follow the controller's broadcasts)")
        weights_topic = d('weights_topic', itf.TRAINING_ACTOR,
                          "the controller's actor broadcasts")
        seed = d('seed', 0, 'seed of the random baseline and of exploration',
                 bounds=(0, prm.INT_MAX))
        max_step = d('max_version_step', 1000, 'a broadcast more versions than this ahead of '
                     'the one in use (same training run) is refused', bounds=(1, 1 << 40))
        given = d('uav_index', -1, 'UAV index k; -1 takes it from the namespace /uav<k>',
                  bounds=(-1, 1 << 16))
        self.stats_path = d('stats_path', '', 'write decision timing (JSON) at exit')
        s = self.params.scenario
        self.k = uav_index(self.get_namespace(), given, s.n_uavs)
        self.obs_dim, self.n_devices, self.n_uavs = self.params.obs_dim, s.n_devices, s.n_uavs
        if self.mode not in AGENT_MODES:
            raise UserError(f'parameter mode: value {self.mode!r} is not allowed; allowed: '
                            f'{", ".join(AGENT_MODES)}')
        if not policy and self.mode == 'train':
            policy = CONTROLLER
        if not policy:
            raise UserError('parameter policy is required: a trained policy (folder or file), '
                            f'{CONTROLLER}, or one of {", ".join(AGENT_BASELINES)}')
        if policy not in (*AGENT_BASELINES, CONTROLLER) and not Path(policy).exists():
            raise UserError(f'policy {policy!r} is neither a baseline this agent can run '
                            f'({", ".join(AGENT_BASELINES)}), {CONTROLLER}, nor an existing '
                            'policy file or folder')
        if self.mode == 'train' and policy in AGENT_BASELINES:
            raise UserError(f'mode train needs a learned actor (policy {CONTROLLER} or a policy '
                            f'file), not the baseline {policy!r}')
        self.devices: dict[tuple[int, int], np.ndarray] = {}
        self.teams: dict[tuple[int, int, int], np.ndarray] = {}
        self.pending: tuple[tuple[int, int, int], np.ndarray] | None = None
        self.last: tuple[int, int, int] | None = None
        self.episode_key: tuple[int, int] | None = None
        self.decision_s = node.Durations(100_000)  # the latest decisions
        self.decisions = 0
        self.first_command_wall: float | None = None
        self.started_wall = node.process_start_wall()

        self.pub_command = self.create_publisher(Float64MultiArray, itf.COMMAND,
                                                 itf.qos_latched())
        # The world's topics, and the controller's weights, only from them and of a bounded
        # size (origin.py); what is refused is counted per reason and topic.
        self.refused: dict[str, dict[str, int]] = {
            why: {} for why in ('foreign', 'oversized', 'undecodable')}
        self.refusal_log = node.Throttle(5.0)
        self.origins = [self._subscribe(topic, cb, n) for topic, cb, n in (
            (itf.DEVICE_POSITIONS_UAV, self._on_devices, 2 * self.n_devices),
            (itf.OBSERVATION, self._on_observation, self.obs_dim))]
        if not ORIGIN_AVAILABLE:
            self.get_logger().warning(NOT_AVAILABLE)
        self.pub_version = self.create_publisher(Int64, itf.POLICY_VERSION, itf.qos_latched())
        self.weights_refused = 0
        # Loaded after the endpoints exist, so that DDS discovery runs while the policy loads.
        if policy in AGENT_BASELINES:
            self.decide = BaselineDecider(policy, self.params, self.k, seed)
        else:
            self.decide = ActorDecider('' if policy == CONTROLLER else policy, self.params,
                                       self.k, explore=self.mode == 'train', seed=seed,
                                       max_step=int(max_step))
            self.pub_version.publish(Int64(data=0))
        # team_state only where the decision reads it (greedy, the planner, the choice actor;
        # the controller's broadcasts, followed in train mode, may bring a choice actor): one
        # message less per slot for a deployed mlp actor.
        self.reads_team = policy == CONTROLLER or self.mode == 'train' or self.decide.needs_team
        if self.reads_team:
            self.origins.append(self._subscribe(itf.TEAM_STATE, self._on_team, 3 * self.n_uavs))
        if self.mode == 'train' or policy == CONTROLLER:
            self.origins.append(subscribe_trusted(self, UInt8MultiArray, weights_topic,
                                                  self._on_weights, itf.qos_latched(),
                                                  self._on_refused, MAX_BYTES + 4096))
        self.decision_rate = health.Rate()
        self.get_logger().info(f'UAV {self.k} ready, policy {policy}, mode {self.mode}')

    def activate(self) -> None:
        """Decide again: at once on the latest observation held while paused."""
        self.active = True
        self._act_pending()

    def deactivate(self) -> None:
        """No decision, no command, until activated (observations are held, the latest)."""

    def _subscribe(self, topic: str, callback, values: int):
        """A world topic of tagged arrays of ``values`` numbers, from the world only."""
        return subscribe_trusted(self, Float64MultiArray, topic, callback,
                                 itf.qos_latched(itf.READER_DEPTH), self._on_refused,
                                 tagged_bound(values))

    def _on_weights(self, msg: UInt8MultiArray) -> None:
        """A broadcast of the controller: the next decision uses it (never in the middle of
        one). Untrusted: whatever is wrong with it, it is refused and counted."""
        before = self.decide.version
        try:
            if len(msg.data) > MAX_BYTES:  # before copying it
                raise UserError(f'actor-weights message of {len(msg.data)} bytes refused (at '
                                f'most {MAX_BYTES})')
            version = self.decide.set_weights(bytes(msg.data))
        except Exception as exc:  # noqa: BLE001 (a forged message must not stop the agent)
            self.weights_refused += 1
            why = str(exc) if isinstance(exc, UserError) else f'{type(exc).__name__}: {exc}'
            self.get_logger().error(f'{why}; keeping version {before}',
                                    throttle_duration_sec=5.0)
            return
        if version != before:
            self.pub_version.publish(Int64(data=int(version)))
            self.get_logger().debug(f'acting with actor version {version}')
            self.write_stats()
        self._act_pending()

    def _on_refused(self, topic: str, why: str) -> None:
        """Count a refused sample; a log line per (topic, why) every 5 s at most. Cheap while
        quiet (a flood comes through here sample by sample): rclpy's throttled logging costs
        more per call than the refusal itself."""
        counts = self.refused[why]
        counts[topic] = counts.get(topic, 0) + 1
        held = self.refusal_log.allow((topic, why), time.monotonic())
        if held is None:
            return
        text = {'foreign': 'from a publisher other than the one this agent takes it from',
                'oversized': 'larger than such a message can be',
                'undecodable': 'that does not deserialize'}[why]
        more = f', {held} more since the last message' if held else ''
        self.get_logger().warning(f'{topic}: a message {text} refused ({why} '
                                  f'#{sum(counts.values())}{more})')

    def _on_devices(self, msg: Float64MultiArray) -> None:
        parsed = arrays.untag(msg, 2 * self.n_devices)
        if parsed is None:
            self.get_logger().warning('malformed device_positions message ignored',
                                      throttle_duration_sec=5.0)
            return
        (run, episode, _), xy = parsed
        self.devices.pop((run, episode), None)
        self.devices[(run, episode)] = xy.reshape(self.n_devices, 2)
        while len(self.devices) > 2:  # keep the two latest maps (the current and previous)
            del self.devices[next(iter(self.devices))]
        self._act_pending()

    def _on_team(self, msg: Float64MultiArray) -> None:
        parsed = arrays.untag(msg, 3 * self.n_uavs)
        if parsed is None or not np.isfinite(parsed[1]).all():
            self.get_logger().warning('malformed team_state message ignored',
                                      throttle_duration_sec=5.0)
            return
        tag, team = parsed
        self.teams.pop(tag, None)
        self.teams[tag] = team.reshape(self.n_uavs, 3)
        while len(self.teams) > 4:  # the current slot's and a few earlier ones
            del self.teams[next(iter(self.teams))]
        self._act_pending()

    def _on_observation(self, msg: Float64MultiArray) -> None:
        parsed = arrays.untag(msg, self.obs_dim)
        if parsed is None:
            self.get_logger().warning('malformed observation ignored', throttle_duration_sec=5.0)
            return
        tag, obs_u = parsed
        if self.last is not None and (tag == self.last or (
                tag[0] == self.last[0] and tag[1:] < self.last[1:])):
            return  # already answered, or older than what was answered
        # The device map of this episode, the team's state of this slot or the first actor
        # weights may still be on the way: the observation waits for them.
        self.pending = (tag, obs_u)
        self._act_pending()

    def _act_pending(self) -> None:
        if self.pending is None or not self.decide.ready or not self.active:
            return
        tag, obs_u = self.pending
        if tag[:2] not in self.devices or (self.decide.needs_team and tag not in self.teams):
            return
        self.pending = None
        self._act(tag, obs_u)

    def _act(self, tag: tuple[int, int, int], obs_u: np.ndarray) -> None:
        if tag[:2] != self.episode_key:
            self.decide.reset()
            self.episode_key = tag[:2]
        t0 = time.perf_counter()
        action = self.decide(obs_u, self.devices[tag[:2]], tag[2], self.teams.get(tag))
        self.decision_s.append(time.perf_counter() - t0)
        self.decisions += 1
        self.health.maybe_beat()
        self.pub_command.publish(arrays.packed(action, ('action',), tag))
        self.last = tag
        if self.first_command_wall is None:
            self.first_command_wall = time.time()
            if self.started_wall is not None:
                self.get_logger().info(f'first command (slot {tag[2]}) '
                                       f'{self.first_command_wall - self.started_wall:.2f} s '
                                       'after process start')

    def health_report(self) -> tuple[int, str, dict]:
        """The agent's beat on /diagnostics: WARN while it waits for actor weights."""
        last = self.decision_s.last()
        refused = {f'{why}_refused': sum(c.values()) for why, c in self.refused.items()}
        values = {'uav': self.k, 'mode': self.mode, 'decisions': self.decisions,
                  'decisions_per_s': self.decision_rate.per_s(self.decisions, time.monotonic()),
                  'decision_time_ms': None if last is None else 1e3 * last,
                  'last_slot': None if self.last is None else '/'.join(map(str, self.last)),
                  'policy_version': getattr(self.decide, 'version', 0),
                  'weights_refused': self.weights_refused, **refused}
        if not self.decide.ready:
            return health.WARN, "waiting for the controller's first actor weights", values
        return health.OK, f'UAV {self.k}: {self.decisions} decisions', values

    def stats(self) -> dict:
        return {'uav': self.k, 'decisions': self.decisions, 'mode': self.mode,
                'policy_version': getattr(self.decide, 'version', 0),
                'weights_refused': self.weights_refused,
                **{why: dict(counts) for why, counts in self.refused.items()},
                'decision_time': node.percentiles_ms(self.decision_s),
                'process_start_wall': self.started_wall,
                'first_command_wall': self.first_command_wall,
                'torch_imported': 'torch' in sys.modules}  # never: the numpy actor

    def close(self) -> None:
        self.write_stats()

    def write_stats(self) -> None:
        if self.stats_path:
            write_json(self.stats_path, self.stats())


def main(args: list[str] | None = None) -> int:
    return node.run_node('uav_agent', UavAgent, args)


if __name__ == '__main__':
    raise SystemExit(main())
