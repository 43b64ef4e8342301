"""``world_sim``: owns one environment of the core model and runs it slot by slot over ROS 2.

Per slot t it publishes the state at the start of the slot (see :mod:`uav_wet_ros.wire.topics`
for the topics), waits for every UAV's command tagged with slot t, then steps
:class:`uav_wet.sim.model.Model` once. Timing modes (parameter ``mode``):

* ``lockstep``: the slot advances as soon as every UAV's command has arrived, or when
  ``slot_timeout`` s have passed, or at once when the UAVs still missing have no publisher on
  their command topic (a stopped agent). The first slot waits ``startup_timeout`` s for all.
* ``realtime``: a slot every 1 / ``rate`` s, with whatever commands have arrived.

The first slot's wait is for UAVs 0 .. ``startup_uavs`` - 1 (-1, the default: every UAV); the
system graph sets it to the number of agents it starts (``n_uavs:=1``: UAV 0 only), so that a
UAV without an agent does not hold the start for ``startup_timeout`` s. Such a UAV hovers with
WET off unless a hand command steers it (the wildcard tag ``[-1, -1, -1]``, see
:mod:`uav_wet_ros.world.commands`).

A UAV without a valid command gets the safe action (hover, WET off): logged and counted as
*missing* (none in time) or *refused* (non-finite values). Finite values outside the action box
are *clamped* (speed to [0, V_max], heading wrapped into [-pi, pi], wet_raw to [-1, 1]) and
counted; the model then keeps the UAV inside the area (``rules.boundary``). Commands for an
earlier slot are *late*, a second one for a slot a *duplicate*, one without a valid tag
*malformed*, one from another publisher than the UAV's agent *foreign*: all counted, none stops
the world (the rules: :class:`uav_wet_ros.world.commands.CommandInbox`, tested without DDS).

The world publishes its parameters' digest (``Params.digest``) on ``world/params_digest``
(latched): a training controller refuses experience made under another reward or scenario.
The episode's initial condition is that of ``uav-wet evaluate`` episode ``seed`` + e
(:func:`uav_wet.sim.model.initial_condition`). With ``record_path`` the finished episode is
written in the OUT.npz layout of ``uav-wet replay`` (:class:`uav_wet.sim.replay.Recorder`), and
next to it ``<name>.inputs.npz``: the initial condition and the applied actions (INIT.npz and
ACTIONS.npz of ``uav-wet replay`` in one file) plus the per-slot fault flags.
"""
from __future__ import annotations

from functools import partial
from pathlib import Path
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.lifecycle import LifecycleNode
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import BatteryState
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import MarkerArray

from uav_wet.fileio import write_json
from uav_wet.params import dump_params
from uav_wet.sim.dynamics import static_only
from uav_wet.sim.model import initial_condition, InitialCondition, Model
from uav_wet.sim.replay import Recorder, save_npz_atomic
from uav_wet_ros import health, node
from uav_wet_ros import parameters as prm
from uav_wet_ros.recorder import own_publishers, reads_every_topic, STREAM_DEPTH
from uav_wet_ros.wire import arrays
from uav_wet_ros.wire import topics as itf
from uav_wet_ros.wire.topics import OBSERVERS, RECORDER_READER
from uav_wet_ros.wire.trust import Origin
from uav_wet_ros.world.commands import CommandInbox, CommandReaders
from uav_wet_ros.world.display import Display
from uav_wet_ros.world.slot_gate import MODES, SlotGate

STOP_FLUSH_S = 8.0  # s a stopped world waits for acknowledgements (up: SIGTERM 10 s after SIGINT)


class WorldSim(node.Managed, LifecycleNode):
    """The world node; see the module docstring."""
    EVENTS_EXECUTOR = True  # rclpy's C++ executor: the Python one's own cost per callback
    REMOVES_READERS = True  # world.commands drops latched readers (node._executor: not on rclpy 7)

    def __init__(self):
        super().__init__('world_sim', **prm.NODE_OPTIONS)
        self.finished = Future()
        self.started = False  # the first activation starts the first episode
        self.managed_init()

    def configure(self) -> None:
        """Parameters, model, endpoints and (stopped) timers; :meth:`activate` starts."""
        self.params = prm.declare_model_params(self)
        d = partial(prm.declare, self)
        # bounds: every number's finite range (prm.declare), refused outside at start and live
        self.seed = d('seed', 0, 'episode e starts from the draw of uav-wet evaluate seed + e',
                      bounds=(0, prm.INT_MAX))
        self.mode = d('mode', 'lockstep', 'lockstep or realtime', constraints='lockstep or '
                      'realtime', check=lambda v: None if v in MODES else
                      f'allowed: {", ".join(MODES)}')
        slot_timeout = d('slot_timeout', 1.0, 'lockstep: s to wait for commands (live)',
                         bounds=(1e-3, 3600.0),
                         check=self._timing_check('slot_timeout', 'lockstep'),
                         apply=self._set_slot_timeout)
        startup_timeout = d('startup_timeout', 30.0, 's the first slot waits for all UAVs',
                            bounds=(1e-3, 86400.0))
        self.startup_uavs = d('startup_uavs', -1, 'the first slot waits for the commands of '
                              'UAVs 0 .. startup_uavs-1 only (-1: every UAV)',
                              bounds=(-1, 1 << 16))
        self.rate = d('rate', 10.0, 'realtime: slots per second (live)', bounds=(0.01, 1000.0),
                      check=self._timing_check('rate', 'realtime'),
                      apply=self._set_rate)
        self.record_path = d('record_path', '', 'write each finished episode here (OUT.npz)')
        self.exit_after_episode = d('exit_after_episode', False,
                                    'exit 0 after `episodes` episodes (else run forever)')
        self.episodes = d('episodes', 1, 'episodes before exit_after_episode ends the node',
                          bounds=(1, prm.INT_MAX))
        self.stats_path = d('stats_path', '', 'write fault counts and slot timing (JSON)')
        self.publish_markers = d('markers', True, 'publish the MarkerArray (live)',
                                 apply=self._set_markers)
        self.log_every_s = d('log_every_s', 5.0, 's between two warnings of one fault of one '
                             'UAV (the counts are in stats_path)', bounds=(0.0, 3600.0))
        self.outage_slots = d('outage_slots', itf.OUTAGE_SLOTS, 'slots of global/* kept for a '
                              'controller that is away (its cover: outage_slots over the slot '
                              "rate); a controller's backlog_slots must be deeper",
                              bounds=(16, 1 << 20))
        self.wait_for_controller = d('wait_for_controller', False,
                                     'the first slot also waits for a global/observation reader')
        self.wait_for_recorder = d('wait_for_recorder', False, 'publish slot 0 once a node '
                                   'named recorder reads every topic (<= startup_timeout s)')
        # The world is the source of /clock: its slot timing runs on the steady wall clock,
        # whatever use_sim_time says (on sim time its timers would wait for itself).
        self.wall = RosClock(clock_type=ClockType.STEADY_TIME)
        if self.get_parameter('use_sim_time').value:
            self.get_logger().warning('use_sim_time is true, but world_sim is the source of '
                                      '/clock: its slots run on the steady wall clock')

        static_only(self.params, 'the ROS 2 world')
        s = self.params.scenario
        self.n_uavs, self.n_devices, self.n_slots = s.n_uavs, s.n_devices, s.n_slots
        self.model = Model(self.params, np.float64)
        self.run = itf.new_run_id()

        latched = itf.qos_latched
        # A bag's recorder is out of the slot loop and may fall behind: a keep-last writer
        # replaces samples not yet acknowledged, so when a bag records, the per-slot streams
        # keep as many as the recorder's readers do.
        stream = partial(itf.qos_stream, STREAM_DEPTH) if self.wait_for_recorder else \
            itf.qos_stream
        self.pub_hoe = self.create_publisher(Float64MultiArray, itf.HOE, stream())
        self.pub_dev_battery = self.create_publisher(Float64MultiArray, itf.DEVICE_BATTERY,
                                                     stream())
        self.pub_positions = self.create_publisher(Float64MultiArray, itf.DEVICE_POSITIONS,
                                                   itf.qos_outage(itf.OUTAGE_MAPS))
        self.pub_obs, self.pub_pose, self.pub_battery, self.pub_uav_devices = [], [], [], []
        self.pub_team = []
        for k in range(self.n_uavs):
            self.pub_team.append(self.create_publisher(
                Float64MultiArray, itf.uav_topic(k, itf.TEAM_STATE), latched()))
            self.pub_uav_devices.append(self.create_publisher(
                Float64MultiArray, itf.uav_topic(k, itf.DEVICE_POSITIONS_UAV), latched()))
            self.pub_obs.append(self.create_publisher(
                Float64MultiArray, itf.uav_topic(k, itf.OBSERVATION), latched()))
            self.pub_pose.append(self.create_publisher(
                PoseStamped, itf.uav_topic(k, itf.POSE), stream()))
            self.pub_battery.append(self.create_publisher(
                BatteryState, itf.uav_topic(k, itf.BATTERY), stream()))
        # Latched deep: a controller joining late or coming back from a crash loses nothing.
        self.pub_global_obs, self.pub_global_action, self.pub_global_reward = (
            self.create_publisher(Float64MultiArray, name, itf.qos_outage(self.outage_slots))
            for name in (itf.GLOBAL_OBSERVATION, itf.GLOBAL_ACTION, itf.GLOBAL_REWARD))
        self.pub_digest = self.create_publisher(String, itf.WORLD_DIGEST, latched())
        self.pub_digest.publish(String(data=self.params.digest()))
        self.pub_params = self.create_publisher(String, itf.WORLD_PARAMS, latched())
        self.pub_params.publish(String(data=dump_params(self.params)))
        self.pub_clock = self.create_publisher(Clock, itf.CLOCK, stream())
        self.pub_markers = self.create_publisher(MarkerArray, itf.MARKERS, stream())
        self.display = Display(self.params, self.pub_pose, self.pub_battery, self.pub_markers,
                               self.publish_markers)

        self.commands = CommandReaders(self, self.n_uavs, self._on_command, self.wall)
        self._can_answer = self.commands.can_answer
        self.inbox = CommandInbox(self.n_uavs, s.max_speed, self.run,
                                  lambda text: self.get_logger().warning(text), self.log_every_s,
                                  [Origin(self, itf.uav_topic(k, itf.COMMAND)) for k in range(
                                      self.n_uavs)])
        self.faults = self.inbox.faults
        self.gate = SlotGate(self.mode, startup_timeout, slot_timeout, self.wait_for_controller)
        self.episodes_done = 0
        self.started_wall = time.perf_counter()
        self.episode = 0
        self.clock_slots = 0  # states published so far: the sim time of /clock, in slots
        self.slots_done = 0  # slots stepped, over every episode
        self.t: int | None = None
        self.slot_rate = health.Rate()
        self.missing_seen = [0] * self.n_uavs  # missing commands at the last beat, per UAV
        # A look at the UAVs again from the executor, armed by reset() (the events executor
        # runs no guard condition).
        self.kick = self.create_timer(1e-4, self._on_kick, clock=self.wall, autostart=False)
        # Made stopped: activate() starts them, deactivate() stops them (the slot is held).
        if self.mode == 'lockstep':
            self.deadline = self.create_timer(startup_timeout, self._on_deadline,
                                              clock=self.wall, autostart=False)
            # The controller's arrival is a graph event, not a message: poll for it.
            self.poll = self.create_timer(0.05, self._maybe_advance, clock=self.wall,
                                          autostart=False)
        else:
            self.deadline = self.create_timer(1.0 / self.rate, self._on_tick, clock=self.wall,
                                              autostart=False)
            self.poll = None
        self.recorder_poll = None
        if self.wait_for_recorder:  # publish nothing per slot before the recorder reads it
            self.recorder_poll = self.create_timer(
                0.05, partial(self._start_when_recorded, startup_timeout), clock=self.wall,
                autostart=False)
        self.get_logger().info(
            f'{self.mode} world: {self.n_uavs} UAVs, {self.n_devices} devices, '
            f'{self.n_slots} slots, seed {self.seed}, run {self.run}')

    def activate(self) -> None:
        """The first time: the first episode (or the wait for the recorder); after a pause:
        the held slot goes on (lockstep: its timeout starts again)."""
        first, self.started = not self.started, True
        waiting = self.recorder_poll is not None and self.t is None and self.episodes_done == 0
        if self.mode != 'lockstep' or not first:
            self.deadline.reset()
        if self.poll is not None:
            self.poll.reset()
        if waiting:
            self.recorder_poll.reset()
        elif first:
            self._begin_episode()

    def deactivate(self) -> None:
        """Hold the slot: no slot ends, no state is published (/clock stops) until activated."""
        for timer in (self.deadline, self.poll, self.kick, self.recorder_poll):
            if timer is not None:
                timer.cancel()
        if self.t is not None:
            self.get_logger().info(f'holding episode {self.episode} slot {self.t}')

    def _start_when_recorded(self, timeout: float) -> None:
        waited = time.perf_counter() - self.started_wall
        if (ready := reads_every_topic(self, RECORDER_READER)) or waited >= timeout:
            self.recorder_poll.cancel()
            if not ready:
                self.get_logger().warning(f'the recorder reads not every topic after '
                                          f'{waited:.1f} s; going on (the bag may lack slot 0)')
            self._begin_episode()

    # -- live parameters ------------------------------------------------------------------------
    def _timing_check(self, name: str, mode: str):
        """The check of ``slot_timeout`` (lockstep) or ``rate`` (realtime) beyond its range:
        once the world runs, refused in the other mode, where it would do nothing."""
        def check(value: float) -> str | None:
            if getattr(self, 'deadline', None) is not None and self.mode != mode:
                return f'{name} applies in {mode} mode; this world runs {self.mode}'
            return None
        return check

    def _set_slot_timeout(self, value: float) -> None:
        self.gate.slot_timeout = float(value)
        if not self.gate.startup:  # the first slot waits startup_timeout
            self.deadline.timer_period_ns = int(self.gate.slot_timeout * 1e9)
            self.deadline.reset()
        self.get_logger().info(f'slot_timeout is now {self.gate.slot_timeout:g} s')

    def _set_rate(self, value: float) -> None:
        self.rate = float(value)
        self.deadline.timer_period_ns = int(1e9 / self.rate)
        self.deadline.reset()
        self.get_logger().info(f'rate is now {self.rate:g} slots/s')

    def _set_markers(self, value: bool) -> None:
        self.publish_markers = bool(value)
        self.display.show_markers(self.publish_markers)

    # -- episode and slot -----------------------------------------------------------------------
    def _begin_episode(self) -> None:
        ic = initial_condition(self.params, self.seed + self.episode)
        self.init = ic
        self.state = self.model.initial_state(InitialCondition(*(a[None] for a in ic)))
        self.recorder = Recorder(self.model, self.state)
        self.ep = {'action': [], **{f: [] for f in ('missing', 'refused', 'clamped')}}
        self.last_wet = None
        self.heading = np.zeros(self.n_uavs)
        self.t = 0
        positions = arrays.packed(ic.device_xy, ('device', 'xy'), self._tag())
        self.pub_positions.publish(positions)
        for pub in self.pub_uav_devices:
            pub.publish(positions)
        self._begin_slot()

    def _tag(self) -> tuple[int, int, int]:
        return self.run, self.episode, self.t

    def _begin_slot(self) -> None:
        self.commands.new_slot()
        self.gate.open(time.perf_counter())
        self.inbox.open_slot(self.episode, self.t)
        obs = self.model.observation(self.state)[0]
        # Before the observations: an agent that needs the team's state has it when s_u comes.
        team = arrays.packed(np.column_stack([self.state.uav_xy[0], self.state.uav_battery[0]]),
                          ('uav', 'xy_battery'), self._tag())
        for k in range(self.n_uavs):
            self.pub_team[k].publish(team)
        for k in range(self.n_uavs):
            self.pub_obs[k].publish(arrays.packed(obs[k], ('state',), self._tag()))
        self._publish_state(obs)
        if self.mode == 'lockstep':
            self.deadline.reset()
            # A UAV without a command publisher (agent stopped) will not answer: look again at
            # once rather than at the deadline (one executor round, so only when needed).
            if not self.gate.startup and not all(self._can_answer(k) for k in range(self.n_uavs)):
                self.kick.reset()

    def _publish_state(self, obs: np.ndarray) -> None:
        """Everything but the per-UAV observations, also for the final t = T. The display-only
        messages (pose, battery, markers) are built only while someone listens."""
        st = self.state
        # Sim time over the world's life (/clock never decreases): every published
        # state is one slot_length after the one before, across episodes too (an episode's
        # final state t = T and the next episode's t = 0 are two states, one slot apart).
        stamp = itf.sim_time(self.clock_slots * self.params.scenario.slot_length)
        self.clock_slots += 1
        self.pub_global_obs.publish(arrays.packed(obs, ('uav', 'state'), self._tag()))
        self.pub_hoe.publish(arrays.packed(st.hoe[0], ('device',)))
        self.pub_dev_battery.publish(arrays.packed(st.device_battery[0], ('device',)))
        self.pub_clock.publish(Clock(clock=stamp))
        self.display.publish(stamp, st.uav_xy[0], st.uav_battery[0], self.heading,
                             st.device_xy[0], st.device_battery[0], st.hoe[0], self.last_wet)

    # -- commands -------------------------------------------------------------------------------
    def _on_command(self, k: int, msg: bytes, info: dict) -> None:
        if self.inbox.receive(k, msg, info) and self.mode == 'lockstep':
            self._maybe_advance()

    # The facts the slot gate decides on. Slot 0's observations are latched: each agent gets
    # them whenever it joins, so the start-up handshake can wait for all.
    def _controller(self) -> bool:  # a reader of global/observation that is no observer
        return any(i.node_name not in OBSERVERS
                   for i in self.get_subscriptions_info_by_topic(itf.GLOBAL_OBSERVATION))

    def _waiting(self) -> list[int]:
        """The UAVs the slot waits for: those without a command (in the first slot, of UAVs 0
        .. startup_uavs-1 only)."""
        waiting = self.inbox.waiting()
        if self.gate.startup and self.startup_uavs >= 0:
            return [k for k in waiting if k < self.startup_uavs]
        return waiting

    def _maybe_advance(self) -> None:
        """Lockstep: step once every UAV that can still answer has answered (not while the
        world is paused: inactive)."""
        if self.active and self.t is not None and self.mode == 'lockstep' and self.gate.answered(
                self._waiting(), self._can_answer, self._controller):
            self._advance()

    def _on_kick(self) -> None:
        self.kick.cancel()
        self._maybe_advance()

    def _on_deadline(self) -> None:
        if self.t is not None and self.gate.timed_out(time.perf_counter()):
            self._advance()

    def _on_tick(self) -> None:
        if self.t is not None and self.gate.tick(time.perf_counter(), self._waiting(),
                                                 self._controller):
            self._advance()

    # -- the step -------------------------------------------------------------------------------
    def _advance(self) -> None:
        wait, first = self.gate.close(time.perf_counter())
        action, missing = self.inbox.close_slot(wait)
        if first:
            if self.poll is not None:
                self.poll.cancel()
                self.deadline.timer_period_ns = int(self.gate.slot_timeout * 1e9)
            if self.wait_for_controller and not self._controller():
                self.get_logger().warning(f'no controller after {wait:.1f} s; going on without')
        self.state, res = self.model.step(self.state, action[None])
        self.recorder.add(self.state, res)
        self.ep['action'].append(action)
        self.ep['missing'].append(missing)
        flags = self.inbox.flags
        for f in ('refused', 'clamped'):
            self.ep[f].append(flags[f])
        tag = self._tag()
        substituted = (missing | flags['refused'])[:, None]
        self.pub_global_action.publish(arrays.packed(np.hstack([action, substituted]),
                                                  ('uav', 'action'), tag))
        self.pub_global_reward.publish(arrays.packed(res.reward[0], ('uav',), tag))
        moved = res.speed[0] > 0
        self.heading = np.where(moved, action[:, 1], self.heading)
        self.last_wet = res.wet[0]
        self.t += 1
        self.slots_done += 1
        self.health.maybe_beat()
        if self.t < self.n_slots:
            self._begin_slot()
        else:
            self._end_episode()

    def _end_episode(self) -> None:
        self._publish_state(self.model.observation(self.state)[0])
        out = self.recorder.result()
        ep = {k: np.asarray(v) for k, v in self.ep.items()}
        self.get_logger().info(
            f'episode {self.episode} (seed {self.seed + self.episode}) done: H_total '
            f'{float(out["h_total"]):.2f}, satisfied {int(out["satisfied"].sum())}/'
            f'{self.n_devices}, UAV energy left {np.round(out["uav_battery"][-1], 1).tolist()} '
            f'W*s, missing commands {ep["missing"].sum(axis=0).tolist()}')
        if self.record_path:
            path = Path(self.record_path)
            save_npz_atomic(path, out)
            save_npz_atomic(path.with_suffix('.inputs.npz'), {
                'uav_xy': self.init.uav_xy, 'device_xy': self.init.device_xy,
                'device_battery': self.init.device_battery, **ep})
        self.episodes_done += 1
        self.write_stats()
        if self.exit_after_episode and self.episodes_done >= self.episodes:
            self.t = None
            self.inbox.shut()
            self.deadline.cancel()
            self.health.farewell(f'{self.episodes_done} episodes done')  # before the wait
            self._flush()
            self.finished.set_result(0)
            return
        self.episode += 1
        self._begin_episode()

    def _flush(self, timeout_s: float = 5.0) -> None:
        """Before exiting, let reliable readers acknowledge the last slots (the controller's, a
        bag's), for at most ``timeout_s`` s in all; else the data goes with the process."""
        from rclpy.duration import Duration
        end = time.monotonic() + timeout_s
        for pub in own_publishers(self) if self.wait_for_recorder else [
                self.pub_global_obs, self.pub_global_action, self.pub_global_reward,
                self.pub_positions, self.pub_digest]:  # all a controller's records need
            left = max(end - time.monotonic(), 0.0)
            if not pub.wait_for_all_acked(Duration(seconds=left)):
                self.get_logger().warning(f'{pub.topic_name}: not acknowledged by every reader '
                                          f'within {timeout_s} s')

    def health_report(self) -> tuple[int, str, dict]:
        """The world's beat on /diagnostics: WARN while a UAV's commands go missing."""
        rate = self.slot_rate.per_s(self.slots_done, time.monotonic())
        missing = self.faults['missing']
        new = [m - s for m, s in zip(missing, self.missing_seen)]
        self.missing_seen = list(missing)
        late = [k for k, n in enumerate(new) if n]
        level, message = health.OK, f'{self.mode}, episode {self.episode} slot {self.t}'
        if self.t is None:
            message = f'{self.mode}, done after {self.episodes_done} episodes'
        if late:
            level = health.WARN
            message += f'; commands of UAV {", ".join(map(str, late))} missing'
        totals = {f'{f}_total': sum(c) for f, c in self.faults.items()}
        return level, message, {'mode': self.mode, 'run': self.run, 'episode': self.episode,
                                'last_slot': self.t, 'slots_done': self.slots_done,
                                'slots_per_s': rate, 'episodes_done': self.episodes_done,
                                'missing_last_s': sum(new), **totals}

    def stats(self) -> dict:
        """Fault counts per UAV and slot timing (the first slot, the start-up wait, excluded)."""
        return {'run': self.run, 'mode': self.mode, 'seed': self.seed,
                'episodes_done': self.episodes_done, **self.gate.stats(), 'faults': self.faults}

    def write_stats(self) -> None:
        if not self.stats_path:
            return
        write_json(self.stats_path, self.stats())

    def close(self) -> None:
        if not self.finished.done():  # stopped by a signal: the last slots still to the readers
            # A controller still taking a backlog (restarted after an outage) may be thousands
            # of slots behind: STOP_FLUSH_S gives it the time to take them.
            self._flush(STOP_FLUSH_S)
        totals = {f: c for f, c in self.faults.items() if any(c)}
        if totals:
            self.get_logger().info(f'fault totals per UAV over {self.episodes_done} episodes: '
                                   f'{totals}')
        self.write_stats()


def main(args: list[str] | None = None) -> int:
    return node.run_node('world_sim', WorldSim, args)


if __name__ == '__main__':
    raise SystemExit(main())
