"""The central controller's join of one simulator's slot records: o, a, r and o' of each slot
(``global/observation``, ``global/action``, ``global/reward``, tagged run, episode, slot), with
the episode's device map (``iot/positions``), checked against the model
(:meth:`uav_wet.sim.model.Model.check_transitions`) in batches, then handed on in order. No
state beyond the slots still joining: a backlog (a controller back from a crash) joins like
live slots. Used by :mod:`uav_wet_ros.central_controller`.

Slots of a run are handed on in order; one after a gap (slots the world produced while this
controller was stopped for longer than the world's history covers, its ``outage_slots``) is
detected from the tags: one log line with the count and the range, counted in ``lost``. The last
slot of each run recorded before this process started (the experience file's tail) counts as
handed on, so a restarted controller detects the gap too.
"""
from __future__ import annotations

from collections.abc import Callable
from functools import partial
import time
from typing import Any

import numpy as np
from std_msgs.msg import Float64MultiArray, String

from uav_wet.sim import physics as ph
from uav_wet.sim.model import Model
from uav_wet_ros.node import Throttle
from uav_wet_ros.wire import arrays
from uav_wet_ros.wire import topics as itf
from uav_wet_ros.wire.decode import tagged_bound
from uav_wet_ros.wire.trust import subscribe_trusted

Tag = tuple[int, int, int]
CHECK_BATCH, FLUSH_PERIOD = 64, 0.05  # slots checked together; s between two flushes


class SlotJoiner:
    """The slot records of one simulator: o, a, r and o' joined by tag, with the device map."""

    def __init__(self, node: Any, sim: str, emit: Callable[[dict], None],
                 handed_on: dict[int, tuple[int, int]] | None = None):
        self.node, self.sim, self.emit = node, sim, emit
        # run -> (episode, slot) of its latest slot handed on (shared by the joiners of a node)
        self.handed_on = {} if handed_on is None else handed_on
        self.lost = 0  # slots of this world's runs that never arrived
        self.recorded = 0  # slots checked and handed on (to the file and the learner)
        self.params = node.params
        self.n_uavs, self.n_slots = node.params.scenario.n_uavs, node.params.scenario.n_slots
        self.n_devices = node.params.scenario.n_devices
        self.obs: dict[Tag, np.ndarray] = {}
        self.z: dict[Tag, np.ndarray] = {}  # Z of each o, computed once (it is Z[t] and Z[t+1])
        self.act: dict[Tag, np.ndarray] = {}
        self.rew: dict[Tag, np.ndarray] = {}
        self.devices: dict[tuple[int, int], np.ndarray] = {}
        self.returns: dict[tuple[int, int], float] = {}
        self.digest: str | None = None
        self.refused = 0
        self.invalid = 0  # slots that are no transition of the model (forged, corrupted)
        self.pending: list[dict] = []  # joined slots not yet checked and emitted
        self.latest: dict[int, tuple[int, int]] = {}  # run -> last slot joined since a flush
        # The worlds' model: under training the scenario with the training reward.
        self.model = Model(node.world_params, np.float64) if node.verify_records else None
        # Deeper than the world's: a late start or a restart gets the slots produced meanwhile
        # and those that come while it takes them (the node's backlog_slots).
        self.backlog = int(getattr(node, 'backlog_slots', itf.BACKLOG_SLOTS))
        qos = itf.qos_latched(self.backlog)
        u, m = self.n_uavs, node.params.obs_dim
        t = partial(itf.sim_topic, sim)
        # Each topic only from the world that publishes it (origin.py): not from a forger; and
        # of a bounded size, checked before it is deserialized.
        self.foreign = self.oversized = 0
        self.refusal_log = Throttle(5.0)
        for kind, topic, cb, q, size in (
                (Float64MultiArray, itf.GLOBAL_OBSERVATION, partial(self._on, self.obs, (u, m)),
                 qos, tagged_bound(u * m)),
                (Float64MultiArray, itf.GLOBAL_ACTION, partial(self._on, self.act, (u, 4)), qos,
                 tagged_bound(u * 4)),
                (Float64MultiArray, itf.GLOBAL_REWARD, partial(self._on, self.rew, (u,)), qos,
                 tagged_bound(u)),
                (Float64MultiArray, itf.DEVICE_POSITIONS, self._on_devices,
                 itf.qos_latched(itf.BACKLOG_MAPS), tagged_bound(2 * self.n_devices)),
                (String, itf.WORLD_DIGEST, self._on_digest, itf.qos_latched(), 1024)):
            subscribe_trusted(node, kind, t(topic), cb, q, self._on_refused, size)

    def _on_refused(self, topic: str, why: str) -> None:
        if why == 'foreign':
            self.foreign += 1
        else:  # oversized, undecodable
            self.oversized += 1
        if self.refusal_log.allow((topic, why), time.monotonic()) is None:
            return  # quiet and cheap: a flood comes through here sample by sample
        self.node.get_logger().warning(
            f'{topic}: a message refused ({why}: only the world this controller takes it from, '
            f'and of the size its records have; {self.foreign + self.oversized} so far)')

    def _on_digest(self, msg: String) -> None:
        known = self.digest is not None
        self.digest = msg.data
        want = self.node.expected_digest
        if want is not None and msg.data == want and not known:
            # Slots joined before the digest came (a backlog delivered ahead of it) waited.
            for tag in sorted(self.rew):
                self._complete(tag)
        if want is not None and msg.data != want:
            self.node.get_logger().error(
                f'world {self.sim or "/"} runs parameters with digest {msg.data}, but training '
                f"needs {want} (this controller's parameter file): its experience is refused; "
                'start the world with the same parameter file and no reward.* overrides (a '
                "re-weighted training reward is the controller's own, train.*)")

    def _on_devices(self, msg: Float64MultiArray) -> None:
        parsed = arrays.untag(msg, 2 * self.n_devices)
        if parsed is None:
            self.node.get_logger().warning('malformed device positions ignored',
                                           throttle_duration_sec=5.0)
            return
        (run, episode, _), xy = parsed
        self.devices[(run, episode)] = xy.reshape(self.n_devices, 2)
        while len(self.devices) > itf.OUTAGE_MAPS:
            del self.devices[next(iter(self.devices))]
        for tag in [k for k in self.obs if k[:2] == (run, episode)]:
            self._complete(tag)

    def _on(self, store: dict[Tag, np.ndarray], shape: tuple[int, ...],
            msg: Float64MultiArray) -> None:
        parsed = arrays.untag(msg, int(np.prod(shape)))
        if parsed is None:
            self.node.get_logger().warning(f'malformed message for a {shape} array ignored',
                                           throttle_duration_sec=5.0)
            return
        tag, data = parsed
        store[tag] = data.reshape(shape)
        if store is self.obs:
            self.z[tag] = ph.similarity(ph.pairwise_sq_dist(store[tag][None, :, 0:2]),
                                        self.params.reward.similarity_rho2)[0]
        run, episode, t = tag
        self._complete((run, episode, t))
        if store is self.obs:
            self._complete((run, episode, t - 1))

    def _complete(self, tag: Tag) -> None:
        """Emit slot ``tag`` once its o, a, r, o' and device map are all there."""
        run, episode, t = tag
        nxt = (run, episode, t + 1)
        if not (tag in self.act and tag in self.rew and tag in self.obs and nxt in self.obs
                and (run, episode) in self.devices):
            return
        want = self.node.expected_digest
        if want is not None and self.digest != want:
            # Unknown (not yet received) or another digest: wait for it, or refuse.
            if self.digest is None:
                return
            self.refused += 1
            for store in (self.act, self.rew, self.obs, self.z):
                store.pop(tag)
            return
        o, o2 = self.obs[tag], self.obs[nxt]
        act, rew = self.act.pop(tag), self.rew.pop(tag)
        last = t + 1 >= self.n_slots
        self.pending.append({
            'run': run, 'episode': episode, 'slot': t, 'obs': o, 'action': act[:, :3],
            'reward': rew, 'next_obs': o2, 'z': self.z[tag], 'next_z': self.z[nxt],
            'terminated': 0.0, 'truncated': float(last), 'substituted': act[:, 3],
            'device_xy': self.devices[(run, episode)]})
        del self.obs[tag], self.z[tag]  # o[t+1] stays: it is the o of slot t + 1
        if last:
            self.obs.pop(nxt, None)
            self.z.pop(nxt, None)
        self.latest[run] = (episode, t)  # slots complete in order (each topic comes in order)
        if self.model is None or len(self.pending) >= CHECK_BATCH:
            self.flush()

    def flush(self) -> None:
        """Check the joined slots against the model (all at once: ~10 us per slot, ~330 one
        by one) and emit the true ones, in order; the controller calls it every
        ``FLUSH_PERIOD`` s and before it closes."""
        for run, (episode, t) in self.latest.items():
            self._prune(run, episode, t)
        self.latest.clear()
        if not self.pending:
            return
        recs, self.pending = self.pending, []
        whys = [None] * len(recs) if self.model is None else self.model.check_transitions(
            *(np.stack([r[k] for r in recs]) for k in
              ('obs', 'action', 'next_obs', 'reward', 'device_xy', 'slot')))
        for rec, why in zip(recs, whys):
            tag = (rec['run'], rec['episode'], rec['slot'])
            if why is not None:
                self.invalid += 1
                self.node.get_logger().warning(
                    f'{self.sim or "/"} slot {tag} dropped: {why} ({self.invalid} so far)',
                    throttle_duration_sec=5.0)
                continue
            self._check_gap(tag)
            self.emit(rec)
            self.recorded += 1
            key = tag[:2]
            self.returns[key] = self.returns.get(key, 0.0) + float(rec['reward'].mean())
            if rec['truncated']:
                self.node.get_logger().info(
                    f'{self.sim + " " if self.sim else ""}episode {key[1]} of run {key[0]} '
                    f'recorded: team return {self.returns.pop(key):.4f}, '
                    f'{self.node.writer.count} records written so far')
        while len(self.returns) > 16:  # episodes whose last slot never came
            del self.returns[next(iter(self.returns))]

    def _check_gap(self, tag: Tag) -> None:
        """Count and log the slots of ``tag``'s run between the last one handed on and it."""
        run, episode, t = tag
        last = self.handed_on.get(run)
        if last is None or (episode, t) <= last:  # a run's first slot, or one seen again
            self.handed_on[run] = max(last or (episode, t), (episode, t))
            return
        self.handed_on[run] = (episode, t)
        e0, t0 = last
        missing = (episode - e0) * self.n_slots + (t - t0) - 1
        if missing <= 0:
            return
        self.lost += missing
        first = (e0, t0 + 1) if t0 + 1 < self.n_slots else (e0 + 1, 0)
        end = (episode, t - 1) if t else (episode - 1, self.n_slots - 1)
        self.node.get_logger().error(
            f'{self.sim or "/"}: {missing} slots of run {run} never arrived (episode {first[0]} '
            f'slot {first[1]} to episode {end[0]} slot {end[1]}): '
            'the world keeps its latest outage_slots slots (a world parameter, '
            f'{itf.OUTAGE_SLOTS} by default) for a controller that is away, and this one was '
            f'away longer ({self.lost} slots lost so far)')

    def _prune(self, run: int, episode: int, t: int) -> None:
        """Forget parts of slots that can no longer complete (older episodes, lost messages)."""
        for store in (self.obs, self.z, self.act, self.rew):
            for old in [k for k in store if k[0] == run and (k[1], k[2]) < (episode, t - 1)]:
                del store[old]
            # an earlier run's leftovers (a backlog being taken holds up to backlog_slots)
            if len(store) > self.backlog + 4 * self.n_slots:
                for old in sorted(store, key=lambda k: (k[0] == run, k))[
                        :len(store) - self.backlog - 2 * self.n_slots]:
                    del store[old]
