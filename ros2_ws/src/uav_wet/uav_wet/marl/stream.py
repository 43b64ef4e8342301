"""Training from a stream of experience records: the learner of the ROS 2 central controller.

:class:`StreamTrainer` holds the :class:`~uav_wet.marl.learner.Learner` of ``uav-wet train``
(same networks, buffer, training reward, update, evaluation and policy files; there is no second
MAGRL) and feeds it experience records of :mod:`uav_wet.records.experience` instead of a VecEnv.
It has no ROS in it: the node (:mod:`uav_wet_ros.central_controller`) gives it records and a
``publish(bytes, version)`` callback, and runs :meth:`StreamTrainer.work` on a learner thread.

How it follows ``uav-wet train`` (the equivalence):

* every record is one transition; the learner owes ``updates_per_step / n_envs`` updates per
  transition once ``learning_starts`` transitions are in and the buffer holds a batch (train
  makes ``updates_per_step`` updates per vector step of ``n_envs`` transitions);
* the stored action is the normalised action that the actor's map sends to the action the world
  applied (:func:`uav_wet.act.mlp_actor.normalised_action`), so a safe action substituted by the
  world is learned as what it was;
* until ``learning_starts`` the broadcast says ``explore = uniform`` and the agents draw uniform
  normalised actions, as train's warm-up does; then they sample from the actor;
* one row of ``progress.csv`` per ``n_envs`` finished episodes (train's iteration), the same
  columns (collisions and out-of-area counts are not in the stream and stay empty), the same
  periodic deterministic evaluation on the same seeds, ``policy/`` and ``best/``.

Differences, inherent in acting over a network: the agents act with weights up to
``publish_every`` updates old (train's collection uses the latest), and the world's episodes come
one after the other instead of ``n_envs`` at once.

The run folder, its rows, evaluation, ``best/``, ``policy/`` and checkpoints are those of
:class:`uav_wet.marl.run.TrainingRun`, the same object ``uav-wet train`` feeds; demonstrations
and DAgger rounds, where the settings ask for them, run here before the first broadcast (the
agents wait for it).

Persistence: ``checkpoint.pt`` (networks, optimiser, temperatures, replay buffer, generators,
counters, the weight version) is written atomically every ``checkpoint_every_s`` seconds and at
the end. It records how many records of the experience file it holds; a restarted trainer loads
it and then replays the file's later records (committed to disk by the node before they reached
the learner), so no committed experience is lost. The weight version is also written to
``version.json`` at every broadcast, so versions keep increasing across restarts.
"""
from __future__ import annotations

from collections.abc import Callable
import json
import os
from pathlib import Path
import time
from typing import Any

import numpy as np

from uav_wet.errors import UserError
from uav_wet.fileio import write_json
from uav_wet.marl.run import CHECKPOINT, PROGRESS, TrainingRun
from uav_wet.sim.model import Model, ObsLayout

VERSION_FILE = 'version.json'


class _Episode:
    """Running statistics of one streamed episode (the episode_* values of VecEnv's info)."""

    def __init__(self, n_devices: int, first_slot: int):
        self.partial = first_slot != 0  # joined mid-episode (restart): no statistics
        self.next_slot = first_slot
        self.hoe_sum = np.zeros(n_devices)
        self.ret = 0.0
        self.all_sat = -1


class StreamTrainer:
    """See the module docstring. ``args`` is an :class:`~uav_wet.marl.settings.Args` (its ``out``
    is the run folder); ``publish(data, version)`` sends a weight broadcast; ``params`` (a
    :class:`~uav_wet.params.Params`) replaces loading ``args.params``."""

    def __init__(self, args: Any, experience_path: str | Path,
                 publish: Callable[[bytes, int], None] | None = None, publish_every: int = 10,
                 checkpoint_every_s: float = 30.0, log: Callable[[str], None] = print,
                 command: str | None = None, params: Any = None):
        from uav_wet.marl.imitation import collect_demonstrations, Dagger, run_dagger

        if publish_every < 1:
            raise UserError(f'publish_every must be >= 1 update, got {publish_every}')
        if checkpoint_every_s <= 0:
            raise UserError(f'checkpoint_every_s must be > 0 s, got {checkpoint_every_s}')
        self.args = args
        self.out = Path(args.out)
        self.publish_cb = publish
        self.publish_every = int(publish_every)
        self.checkpoint_every_s = float(checkpoint_every_s)
        self.log = log
        self.run = TrainingRun(args, command, params, collector='ros2 experience stream',
                               resume=None, checkpoint_rows=False, log=log)
        self.lr = self.run.lr
        p = self.lr.params
        self.n_devices, self.n_slots = p.scenario.n_devices, p.scenario.n_slots
        self.threshold = p.energy.device_threshold
        # The worlds run the scenario's own reward; a run that trains on another one (train_xi0,
        # train_xi2, the -hoe methods) takes it from the model (see training_reward).
        self.reward_model = None if self.lr.env_params.digest() == p.digest() else \
            Model(self.lr.env_params, np.float64)
        self.experience_path = Path(experience_path)
        self.version = 0
        self.run_id = int.from_bytes(os.urandom(4), 'little') & 0x7FFFFFFF or 1
        self.records = 0  # experience-file records this learner has read (a file position)
        self.episodes: dict[tuple[int, int], _Episode] = {}
        self.replayed = 0
        self.rolled_back = 0  # diverged states (non-finite weights) put back to the last good
        self.good: dict[str, Any] | None = None  # the learner's state at the last broadcast
        dagger = Dagger(self.lr) if args.dagger_iterations > 0 else None

        def collector_state() -> dict[str, Any]:
            return {'version': self.version, 'run': self.run_id, 'records': self.records,
                    **(dagger.state() if dagger is not None else {})}

        self.run.collector_state = collector_state
        if self.run.resumed:
            ex = self.run.extra
            self.version, self.run_id, self.records = ex['version'], ex['run'], ex['records']
            if dagger is not None:
                dagger.load(ex)
        vfile = self.out / VERSION_FILE
        if vfile.exists():
            try:
                v = json.loads(vfile.read_text())
                if int(v.get('run', -1)) == self.run_id:
                    self.version = max(self.version, int(v['version']))
            except (ValueError, KeyError, TypeError):
                log(f'{vfile} unreadable; weight versions continue from the checkpoint')
        if self.lr.demo_buffer is not None and len(self.lr.demo_buffer) == 0:
            log(f'{collect_demonstrations(self.lr)} demonstration transitions stored')
        if dagger is not None and not dagger.done:
            run_dagger(self.run, dagger, lambda fig, row, _: log(
                f'DAgger round {fig["round"]}: {fig["states"]} states, accuracy '
                f'{fig["accuracy"]:.3f}'))
        self._replay_file()
        self.last_ckpt = time.perf_counter()
        self.explore = 'actor' if self.learning else 'uniform'
        self.publish()

    # -- the run's state, as the node reads it ---------------------------------------------------
    @property
    def finished(self) -> bool:
        return self.run.finished

    @property
    def learning(self) -> bool:
        return self.run.learning

    @property
    def resumed(self) -> bool:
        return self.run.resumed

    @property
    def updates(self) -> int:
        return self.run.updates

    @property
    def global_step(self) -> int:
        return self.run.global_step

    @property
    def iteration(self) -> int:
        return self.run.iteration

    @property
    def train_s(self) -> float:
        return self.run.train_s

    # -- persistence ------------------------------------------------------------------------------
    def checkpoint(self) -> None:
        """Write ``checkpoint.pt`` atomically (the state as of the last record taken in); a
        diverged learner is first put back (:meth:`healthy`)."""
        self.healthy()
        self.run.checkpoint()
        self.last_ckpt = time.perf_counter()

    def maybe_checkpoint(self) -> bool:
        if time.perf_counter() - self.last_ckpt >= self.checkpoint_every_s:
            self.checkpoint()
            return True
        return False

    def _replay_file(self) -> None:
        """Take in the experience file's records after those the checkpoint holds (written by
        the node before a crash or stop, not yet in the checkpoint)."""
        from uav_wet.records.experience import read_experience

        if not self.experience_path.exists() or self.experience_path.stat().st_size == 0:
            if self.records:
                raise UserError(f'{self.out / CHECKPOINT} holds {self.records} records of '
                                f'{self.experience_path}, which is missing')
            return
        header, recs = read_experience(self.experience_path)
        first = int(header.get('first_record', 0))  # before it: segments gone (retention)
        n = first + len(recs['slot'])
        if n < self.records:
            raise UserError(f'{self.experience_path} has {n} records but the checkpoint holds '
                            f"{self.records} of it: not the run's experience file")
        if 'device_xy' not in recs:
            raise UserError(f'{self.experience_path} is a version-1 experience file (no device '
                            'positions); training needs version 2')
        if first > self.records:
            self.log(f'records {self.records}..{first - 1} of {self.experience_path} were '
                     'deleted by its retention (experience_keep) before this resume took them '
                     'in: lost')
        todo = {k: v[max(self.records - first, 0):] for k, v in recs.items()}
        self.replayed = len(todo['slot'])
        self.add_records(todo)
        self.records = n  # the position in the file (with the records retention deleted)
        if self.replayed:
            self.log(f'took in {self.replayed} records of {self.experience_path} written after '
                     'the checkpoint')

    # -- experience -------------------------------------------------------------------------------
    def add_records(self, recs: dict[str, np.ndarray]) -> None:
        """Take in n experience records (fields of :mod:`uav_wet.records.experience`, n first)."""
        n = len(recs['slot'])
        if n == 0:
            return
        f32 = np.float32
        a_norm, option = self.lr.stored_action(recs['action'], recs['obs'], recs['device_xy'])
        reward = self.training_reward(recs)
        was_learning = self.learning
        self.run.add_stream(recs['obs'].astype(f32), a_norm.astype(f32),
                            reward.astype(f32), recs['next_obs'].astype(f32),
                            recs['z'].astype(f32), recs['next_z'].astype(f32),
                            recs['terminated'].astype(f32), recs['truncated'].astype(f32),
                            recs['device_xy'].astype(f32), option=option,
                            t=recs['slot'].astype(f32))
        self.records += n
        for j in range(n):
            self._episode_stats({**{k: v[j] for k, v in recs.items()}, 'reward': reward[j]})
        if self.learning and not was_learning:
            self.explore = 'actor'
            self.publish()

    def training_reward(self, recs: dict[str, np.ndarray]) -> np.ndarray:
        """The training reward (n, U) of recorded slots. The worlds run the scenario's reward
        (the records' ``reward``); where the run trains on another one (``train_xi0``,
        ``train_xi2``, the -hoe methods) each slot's reward is :meth:`Model.step`'s under the
        run's training parameters, from the slot's recorded state and applied action: bit for
        bit what a world of those parameters would have published (the model is
        deterministic), with no setting to pass to the worlds."""
        if self.reward_model is None:
            return recs['reward']
        state = ObsLayout(self.n_devices).state(recs['obs'], recs['device_xy'], recs['slot'])
        return self.reward_model.step(state, recs['action'])[1].reward

    def _episode_stats(self, r: dict[str, np.ndarray]) -> None:
        key = (int(r['run']), int(r['episode']))
        t = int(r['slot'])
        ep = self.episodes.get(key)
        if ep is None:
            ep = self.episodes[key] = _Episode(self.n_devices, t)
        if t != ep.next_slot:
            ep.partial = True  # a slot lost on the way: no statistics for this episode
        ep.next_slot = t + 1
        lay = ObsLayout(self.n_devices)
        nxt = r['next_obs']
        ep.hoe_sum += nxt[0, lay.hoe]
        ep.ret += float(np.mean(r['reward']))
        sat = nxt[0, lay.device_battery] >= self.threshold
        if ep.all_sat < 0 and sat.all():
            ep.all_sat = t + 1
        if r['truncated'] > 0 or t + 1 >= self.n_slots:
            del self.episodes[key]
            if not ep.partial:
                for row in self.run.end_episodes([{
                        'return': ep.ret, 'h_total': float(ep.hoe_sum[~sat].sum()),
                        'hoe_area': float(ep.hoe_sum.sum()), 'all_satisfied': float(sat.all()),
                        'uav_battery_min': float(nxt[:, lay.uav_battery].min()),
                        'slots': float(ep.all_sat if ep.all_sat >= 0 else self.n_slots + 1)}]):
                    self._log_row(row)
        if len(self.episodes) > 64:  # episodes whose end never came (a world stopped)
            for k in list(self.episodes)[:len(self.episodes) - 32]:
                del self.episodes[k]

    def _log_row(self, row: dict[str, Any]) -> None:
        ev = self.run.last_eval if 'eval_all_satisfied_rate' in row else None
        self.log(f'iteration {row["iteration"]}: {row["episodes"]} episodes, '
                 f'{row["updates"]} updates, return {row["return"]:.2f}, H_total '
                 f'{row["h_total"]:.0f}, all satisfied {row["all_satisfied"]:.2f}'
                 + (f', eval all satisfied {ev["all_satisfied_rate"]:.2f}' if ev else ''))

    # -- learning ---------------------------------------------------------------------------------
    def owed(self) -> int:
        """Updates the experience so far asks for and that are not done yet."""
        return self.run.owed()

    def work(self, max_updates: int = 1) -> int:
        """Up to ``max_updates`` owed updates (each ``agent.update`` of a sampled batch, as in
        train); broadcasts every ``publish_every`` updates. Returns how many it made."""
        def after(updates: int) -> None:
            if updates % self.publish_every == 0:
                self.publish()
        return self.run.learn(max_updates, after)

    def healthy(self) -> bool:
        """Whether every weight and optimiser value of the learner is finite; if not (an update
        diverged), put back its state of the last broadcast, count it and say so."""
        import copy

        import torch

        if all(bool(torch.isfinite(t).all()) for t in _tensors(self.lr.agent.checkpoint_state())
               if t.is_floating_point()):
            return True
        self.rolled_back += 1
        if self.good is not None:
            self.lr.agent.load_checkpoint_state(copy.deepcopy(self.good))
        back = f'put back to version {self.version}' if self.good else 'no good state yet'
        self.log(f'learner diverged (non-finite weights) after {self.updates} updates: {back} '
                 f'({self.rolled_back} so far); nothing broadcast')
        return False

    def publish(self) -> None:
        """Broadcast the current actor as the next version (and record the version), unless
        the learner diverged since the last one (:meth:`healthy`)."""
        import copy

        from uav_wet.act.weights import encode_weights

        if not self.healthy():
            return
        self.good = copy.deepcopy(self.lr.agent.checkpoint_state())
        self.version += 1
        config, arrays = self.lr.actor_message_parts(self.updates)
        data = encode_weights(config, arrays, self.version, self.run_id, self.explore)
        write_json(self.out / VERSION_FILE,
                   {'run': self.run_id, 'version': self.version, 'updates': self.updates})
        if self.publish_cb is not None:
            self.publish_cb(data, self.version)

    def stats(self) -> dict[str, Any]:
        return {'transitions': self.global_step, 'records': self.records,
                'updates': self.updates, 'owed_updates': self.owed(), 'version': self.version,
                'run': self.run_id, 'iteration': self.iteration, 'buffer': len(self.lr.buffer),
                'resumed': self.resumed, 'replayed_records': self.replayed,
                'explore': self.explore, 'finished': self.finished,
                'rolled_back': self.rolled_back,
                'train_s': round(self.train_s, 2)}

    def close(self) -> None:
        """The last checkpoint and policy/ (also after a SIGINT)."""
        self.run.write_policy(self.out / 'policy')
        self.checkpoint()
        self.run.close()


def _tensors(obj: Any):
    """Every tensor in a nested state (dicts, lists)."""
    import torch
    if isinstance(obj, torch.Tensor):
        yield obj
    elif isinstance(obj, dict):
        for v in obj.values():
            yield from _tensors(v)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            yield from _tensors(v)


__all__ = ['CHECKPOINT', 'PROGRESS', 'StreamTrainer', 'VERSION_FILE']
