"""``central_controller``: collects every slot's experience tuple (o, a, r, o', Z, Z') and, in
training mode, trains MAGRL on it and broadcasts the actors to the UAV agents.

For each simulator namespace in parameter ``sims`` (default: the node's own, so one world
started without a namespace; ``['/sim0', '/sim1']`` for several) it subscribes to the world's
``global/observation`` (o[t] for t = 0..T), ``global/action`` (the actions the world applied in
slot t, with the substituted flags), ``global/reward`` (r[t]) and ``iot/positions`` (the
episode's device map), joins them by their tag [run, episode, slot], computes the similarity
matrices Z[t], Z[t+1] (eq. 12, the core's :func:`uav_wet.sim.physics.similarity`) and appends
one record per slot to ``experience_path`` (format: :mod:`uav_wet.records.experience`).

``mode: train`` also runs :class:`uav_wet.marl.stream.StreamTrainer`, the learner
of ``uav-wet train`` (same networks, buffer, update, evaluation and files), on a learner thread:
every record, once written to the experience file, goes to it; it makes the updates owed and
publishes the actor every ``publish_every`` updates on ``training/actor``
(std_msgs/UInt8MultiArray, latched: the safetensors bytes of :mod:`uav_wet.act.weights`, with
the version in the metadata) and the version alone on ``training/version`` (std_msgs/Int64,
latched). Settings of the run are parameters ``train.<name>`` (every field of
:class:`uav_wet.marl.settings.Args`, e.g. ``train.width``); the run folder is ``out``. A restarted
controller continues from ``out/checkpoint.pt``. The worlds run the scenario file's reward (a
run that trains on a re-weighted one derives it from each slot: the stream trainer's
``training_reward``): each world publishes its parameter digest on ``world/params_digest``, and
experience from a world whose digest is not this node's scenario's is refused (counted,
logged). Every joined slot is checked against the model before it is written or learnt from
(``verify_records``, default true: the world's model is deterministic, so that o' and r must be
what ``Model.step`` gives from o and the applied a, bit for bit): a forged, corrupted or
non-finite record is dropped and counted (``invalid`` in the stats); slots are
checked 64 at a time or every 50 ms, ~10-30 us of CPU each. With ``exit_when_done`` the node
exits 0 once the run's episodes or ``train.max_minutes`` are reached.
"""
from __future__ import annotations

from collections import deque
from dataclasses import fields
from functools import partial
from pathlib import Path
import queue
import threading
import time
from typing import Any

import numpy as np
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.lifecycle import LifecycleNode
from rclpy.task import Future
from std_msgs.msg import Int64, MultiArrayDimension, UInt8MultiArray

from uav_wet.errors import UserError
from uav_wet.fileio import write_json
from uav_wet.records.experience import ExperienceWriter, WriteError
from uav_wet_ros import health, node
from uav_wet_ros import parameters as prm
from uav_wet_ros.controller.slot_joiner import FLUSH_PERIOD, SlotJoiner
from uav_wet_ros.wire import topics as itf

MODES = ('record', 'train')
ON_WRITE_ERROR = ('continue', 'stop')


def train_args(node: LifecycleNode, out: str) -> Any:
    """The training settings from parameters ``train.<field>`` (defaults as ``uav-wet
    train``'s), read by :func:`uav_wet.marl.settings.settings_from` like every front door."""
    from uav_wet.marl.settings import Args, field_help, SET_BY_CONTROLLER, settings_from

    helps = field_help()
    values: dict[str, Any] = {}
    for f in fields(Args):
        if f.name in SET_BY_CONTROLLER:
            continue
        # A wide finite range for the descriptor; the settings' own checks (settings_from)
        # hold each value to what the setting allows.
        wide = None if isinstance(f.default, (bool, str)) else \
            (-(1 << 62), 1 << 62) if isinstance(f.default, int) else (-1e12, 1e12)
        values[f.name] = prm.declare(node, f'train.{f.name}', f.default,
                                     f'uav-wet train --{f.name.replace("_", "-")}: '
                                     f'{helps.get(f.name, "")}', bounds=wide)
    return settings_from(None, {**values, 'out': out, 'resume': False, 'progress': False,
                                'tensorboard': False}, 'central_controller train.*')


FAULT_COUNTS = ('refused', 'invalid', 'foreign', 'oversized', 'lost')  # of the slot joiners
COUNTS = ('recorded', *FAULT_COUNTS)  # per simulator in the statistics file


class CentralController(node.Managed, LifecycleNode):
    """The controller node; see the module docstring."""
    EVENTS_EXECUTOR = True  # rclpy's C++ executor: about half the CPU per callback of Python's
    REMOVES_READERS = True  # deactivate drops the joiners' readers (node._executor: rclpy 7)

    def __init__(self):
        super().__init__('central_controller', **prm.NODE_OPTIONS)
        self.finished = Future()
        self.joiners: list[SlotJoiner] = []
        self.past: dict[str, dict[str, int]] = {}  # sim -> fault counts of earlier activations
        self.managed_init()

    def configure(self) -> None:
        """Parameters, the run (train: the trainer resumes what the run folder holds) and the
        experience file; recording and learning start with :meth:`activate`."""
        self.params = prm.declare_model_params(self, node_groups=('train',))
        d = partial(prm.declare, self)
        self.mode = d('mode', 'record', 'record (experience only) or train (also learn)',
                      constraints='record or train',
                      check=lambda v: None if v in MODES else f'allowed: {", ".join(MODES)}')
        sims = d('sims', [''], "simulator namespaces, e.g. ['/sim0', '/sim1'] ('' = own)")
        out = d('out', 'runs/distributed', 'train: run folder (checkpoint, logs, policies)')
        path = d('experience_path', '', 'append-only experience file '
                 "(uav_wet.records.experience); '' = experience.uwx, in train mode "
                 'out/experience.uwx')
        segment_mb = d('experience_segment_mb', 256,
                       'rotate the experience file into PATH.000001, ... at this size (MiB); '
                       '0: never', bounds=(0, 1 << 20))
        keep = d('experience_keep', 4, 'rotated experience segments kept, the newest (0: all); '
                 'the file and its segments hold at most (keep + 1) x experience_segment_mb',
                 bounds=(0, 1 << 20))
        self.stats_path = d('stats_path', '', 'write counters and rates (JSON) every second')
        self.exit_when_done = d('exit_when_done', True,
                                'train: exit 0 when the run has its episodes')
        self.trainer = None
        self.verify_records = d('verify_records', True, 'check each slot against the model '
                                "before it is recorded (o' and r from o and a)")
        self.on_write_error = d('on_write_error', 'continue',
                                'a record that cannot be written (a full disk): continue (count '
                                'it, log it once per log_every_s, record on when there is '
                                'room) or stop (exit 1, the file whole)',
                                constraints='continue or stop',
                                check=lambda v: None if v in ON_WRITE_ERROR else
                                f'allowed: {", ".join(ON_WRITE_ERROR)}')
        self.backlog_slots = d('backlog_slots', itf.BACKLOG_SLOTS, 'depth of the readers of '
                               "each world's global/* (at least 4 x the worlds' outage_slots: a "
                               'controller back from an outage takes the backlog while the world '
                               'goes on)', bounds=(64, 1 << 22))
        self.log_every_s = d('log_every_s', 5.0, 's between two log lines of one kind of fault',
                             bounds=(0.1, 3600.0))
        publish_every = d('publish_every', 10, 'train: updates between actor broadcasts (live)',
                          bounds=(1, 1_000_000), check=lambda v: self._train_only(),
                          apply=partial(self._set_trainer, 'publish_every', int))
        checkpoint_every_s = d('checkpoint_every_s', 30.0,
                               'train: s between checkpoints (live)', bounds=(0.1, 86400.0),
                               check=lambda v: self._train_only(),
                               apply=partial(self._set_trainer, 'checkpoint_every_s', float))
        sims = [str(s) for s in sims] or ['']
        if len(set(sims)) != len(sims):
            raise UserError(f'parameter sims: {sims} names a simulator twice')
        if not path:
            path = str(Path(out) / 'experience.uwx') if self.mode == 'train' else 'experience.uwx'
        self.sims = sims
        self.expected_digest: str | None = None
        self.world_params = self.params  # what the worlds run
        # (wall, transitions, updates) once a second: the last 10 minutes
        self.samples: deque[tuple[float, int, int]] = deque(maxlen=600)
        self.lock = threading.Lock()
        self.stop_event = threading.Event()
        self.learner_error: BaseException | None = None
        if self.mode == 'train':
            from uav_wet.marl.stream import StreamTrainer

            args = train_args(self, out)
            self.pub_weights = self.create_publisher(UInt8MultiArray, itf.TRAINING_ACTOR,
                                                     itf.qos_latched())
            self.pub_version = self.create_publisher(Int64, itf.TRAINING_VERSION,
                                                     itf.qos_latched())
            # The run's scenario is this node's parameters (its --params-file); train.params is
            # only recorded in the policy files.
            self.trainer = StreamTrainer(args, path, self._publish, int(publish_every),
                                         float(checkpoint_every_s),
                                         lambda m: self.get_logger().info(m),
                                         command='central_controller mode:=train',
                                         params=self.params)
            self.world_params = self.trainer.lr.params
            self.expected_digest = self.world_params.digest()
            self.queue: queue.SimpleQueue = queue.SimpleQueue()
        # After the trainer took in what the file holds: the writer appends from here on.
        self.writer = ExperienceWriter(path, self.params, segment_mb << 20, keep)
        self.write_failed = 0
        self.write_throttle = node.Throttle(self.log_every_s)
        self.handed_on: dict[int, tuple[int, int]] = {}  # the latest slot of each run
        for run, episode, slot in self.writer.recent.keys():
            self.handed_on[run] = max(self.handed_on.get(run, (episode, slot)), (episode, slot))
        self.joiner_readers: set = set()
        self.record_rate, self.update_rate = health.Rate(), health.Rate()
        self.health_seen = {'write_failed': 0, 'lost': 0}
        if self.stats_path:
            # steady: stats every wall second, also when use_sim_time is true
            self.create_timer(1.0, self._write_stats,
                              clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(FLUSH_PERIOD, self._flush, clock=RosClock(
            clock_type=ClockType.STEADY_TIME))
        self.thread: threading.Thread | None = None
        if self.trainer is not None:
            st = self.trainer.stats()
            self.get_logger().info(
                f'training {self.trainer.args.method} on {", ".join(s or "/" for s in sims)}: '
                f'{"resumed" if st["resumed"] else "new"} run in {out} ({st["transitions"]} '
                f'transitions, {st["updates"]} updates, weight version {st["version"]})')
        self.get_logger().info(f'recording experience to {path} '
                               f'({self.writer.existing} records already there)')

    def activate(self) -> None:
        """Read the worlds (a reactivated controller takes the slots they kept meanwhile,
        their outage_slots; a gap beyond is logged and counted) and, in train mode, learn."""
        before = node._entities(self)
        self.joiners = [SlotJoiner(self, s, self._on_record, self.handed_on) for s in self.sims]
        self.joiner_readers = node._entities(self) - before
        if self.trainer is not None:
            self.stop_event.clear()
            self.thread = threading.Thread(target=self._learn, name='learner', daemon=True)
            self.thread.start()

    def deactivate(self) -> None:
        """Stop reading and learning; the worlds keep their latest outage_slots slots for
        the next activation."""
        self._flush()
        self._stop_learner()
        node._destroy(self, self.joiner_readers)
        self._made -= self.joiner_readers
        self.joiner_readers = set()
        for j in self.joiners:
            past = self.past.setdefault(j.sim, {})
            for k in COUNTS:
                past[k] = past.get(k, 0) + getattr(j, k)
        self.joiners = []

    def _stop_learner(self) -> None:
        if self.thread is not None:
            self.stop_event.set()
            self.thread.join(timeout=60.0)
            self.thread = None

    def per_sim(self, name: str) -> dict[str, int]:
        """A fault count of the joiners per simulator, over every activation."""
        out = {sim: past.get(name, 0) for sim, past in self.past.items()}
        for j in self.joiners:
            out[j.sim] = out.get(j.sim, 0) + getattr(j, name)
        return out

    def counts(self, name: str) -> int:
        """A fault count of the joiners, over every activation and simulator."""
        return sum(self.per_sim(name).values())

    # -- live parameters ------------------------------------------------------------------------
    def _train_only(self) -> str | None:
        if getattr(self, 'writer', None) is not None and self.trainer is None:
            return 'applies in train mode; this controller records only'
        return None

    def _set_trainer(self, name: str, kind: type, value: Any) -> None:
        with self.lock:
            setattr(self.trainer, name, kind(value))
        self.get_logger().info(f'{name} is now {value}')

    # -- experience -----------------------------------------------------------------------------
    def _on_record(self, rec: dict) -> None:
        try:
            written = self.writer.append(rec)
        except WriteError as exc:
            self.write_failed += 1
            held = self.write_throttle.allow('write', time.monotonic())
            if held is not None:
                more = f' ({held} more since the last)' if held else ''
                self.get_logger().error(f'{exc}{more}')
            if self.on_write_error == 'stop' and not self.finished.done():
                self.get_logger().error('on_write_error is stop: stopping')
                self.finished.set_result(1)
            return
        if written and self.trainer is not None:
            self.queue.put(rec)  # committed to the file first: a restart replays it
        self.health.maybe_beat()  # its timers may run late behind the learner

    # -- learning (learner thread) ---------------------------------------------------------------
    def _learn(self) -> None:
        tr = self.trainer
        try:
            while not self.stop_event.is_set() and not tr.finished:
                recs = []
                try:
                    recs.append(self.queue.get(timeout=0.0 if tr.owed() else 0.05))
                    while len(recs) < 256:
                        recs.append(self.queue.get_nowait())
                except queue.Empty:
                    pass
                with self.lock:
                    if recs:
                        tr.add_records({k: np.stack([np.asarray(r[k]) for r in recs])
                                        for k in recs[0]})
                    tr.work(max_updates=4)
                    tr.maybe_checkpoint()
            if tr.finished:
                self.get_logger().info(f'training done: {tr.stats()}')
        except BaseException as exc:  # shown, and the node exits with an error
            self.learner_error = exc
            self.get_logger().error(f'learner thread failed: {type(exc).__name__}: {exc}')
        finally:
            done = tr.finished and self.exit_when_done
            if done and self.learner_error is None:
                self.farewell_reason = health.TRAINING_DONE  # simulator hosts stop on it
            if not self.finished.done() and (done or self.learner_error is not None):
                self.finished.set_result(0 if self.learner_error is None else 1)

    def _publish(self, data: bytes, version: int) -> None:
        msg = UInt8MultiArray()
        msg.layout.dim = [MultiArrayDimension(label=f'actor.safetensors v{version}',
                                              size=len(data), stride=len(data))]
        msg.data = data
        self.pub_weights.publish(msg)
        self.pub_version.publish(Int64(data=int(version)))

    def _write_stats(self) -> None:
        now = time.time()
        st: dict[str, Any] = {'mode': self.mode, 'wall': now, 'records': self.writer.count,
                              'rotations': self.writer.rotations,
                              'write_failed': self.write_failed,
                              **{k: self.per_sim(k) for k in COUNTS}}
        if self.trainer is not None:
            with self.lock:
                st.update(self.trainer.stats())
            self.samples.append((now, st['transitions'], st['updates']))
            st['samples'] = list(self.samples)
        write_json(self.stats_path, st, indent=None)

    def health_report(self) -> tuple[int, str, dict]:
        """The controller's beat on /diagnostics: ERROR once the learner failed, WARN while
        records cannot be written or slots were lost since the last beat. Read without the
        learner's lock (plain counters): the beat must not wait for an update."""
        now = time.monotonic()
        lost = self.counts('lost')
        values: dict[str, Any] = {
            'mode': self.mode, 'records_written': self.writer.count,
            'records_per_s': self.record_rate.per_s(self.writer.count, now),
            'lag_slots': sum(len(j.pending) for j in self.joiners),
            'write_failed': self.write_failed, 'lost_slots': lost,
            'refused_total': sum(self.counts(k) for k in ('refused', 'foreign', 'oversized',
                                                          'invalid'))}
        tr = self.trainer
        if tr is not None:
            values.update({'updates': tr.updates, 'transitions': tr.global_step,
                           'learner_updates_per_s': self.update_rate.per_s(tr.updates, now),
                           'weight_version': tr.version,
                           'learner_queue': self.queue.qsize()})
        new_failed = self.write_failed - self.health_seen['write_failed']
        new_lost = lost - self.health_seen['lost']
        self.health_seen = {'write_failed': self.write_failed, 'lost': lost}
        if self.learner_error is not None:
            return health.ERROR, f'the learner failed: {self.learner_error}', values
        if new_failed:
            return health.WARN, f'{new_failed} records not written (see the log)', values
        if new_lost:
            return health.WARN, f'{new_lost} slots lost (the controller was away)', values
        return health.OK, f'{self.mode}: {self.writer.count} records', values

    def _flush(self) -> None:
        for joiner in self.joiners:
            joiner.flush()

    def close(self) -> None:
        self._flush()  # the slots joined since the last flush
        if self.trainer is not None:
            self._stop_learner()
            with self.lock:
                self.trainer.close()  # the last checkpoint and policy/
        self.writer.close()
        if self.stats_path:
            self._write_stats()

    def cleanup(self) -> None:
        """Unconfigure: what :meth:`close` does (the last checkpoint, the file closed)."""
        self.close()


def main(args: list[str] | None = None) -> int:
    return node.run_node('central_controller', CentralController, args)


if __name__ == '__main__':
    raise SystemExit(main())
