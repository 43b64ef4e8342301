"""Training from a stream of experience records: the learner of the ROS 2 central controller.

:class:`StreamTrainer` holds the :class:`~uav_wet.marl.learner.Learner` of ``uav-wet train``
(same networks, buffer, training reward, update, evaluation and policy files; there is no second
MAGRL) and feeds it experience records of :mod:`uav_wet.experience` instead of a VecEnv.
It has no ROS in it: the node (:mod:`uav_wet_ros.central_controller`) gives it records and a
``publish(bytes, version)`` callback, and runs :meth:`StreamTrainer.work` on a learner thread.

How it follows ``uav-wet train`` (issue 5, "equivalence"):

* every record is one transition; the learner owes ``updates_per_step / n_envs`` updates per
  transition once ``learning_starts`` transitions are in and the buffer holds a batch (train
  makes ``updates_per_step`` updates per vector step of ``n_envs`` transitions);
* the stored action is the normalised action that the actor's map sends to the action the world
  applied (:func:`uav_wet.marl.inference.normalised_action`), so a safe action substituted by the
  world is learned as what it was;
* until ``learning_starts`` the broadcast says ``explore = uniform`` and the agents draw uniform
  normalised actions, as train's warm-up does; then they sample from the actor;
* one row of ``progress.csv`` per ``n_envs`` finished episodes (train's iteration), the same
  columns (collisions and out-of-area counts are not in the stream and stay empty), the same
  periodic deterministic evaluation on the same seeds, ``policy/`` and ``best/``.

Differences, inherent in acting over a network: the agents act with weights up to
``publish_every`` updates old (train's collection uses the latest), and the world's episodes come
one after the other instead of ``n_envs`` at once.

Persistence: ``checkpoint.pt`` (networks, optimiser, temperatures, replay buffer, generators,
counters, the weight version) is written atomically every ``checkpoint_every_s`` seconds and at
the end. It records how many records of the experience file it holds; a restarted trainer loads
it and then replays the file's later records (committed to disk by the node before they reached
the learner), so no committed experience is lost. The weight version is also written to
``version.json`` at every broadcast, so versions keep increasing across restarts.
"""
from __future__ import annotations

from collections.abc import Callable
import csv
from dataclasses import asdict
import json
import math
import os
from pathlib import Path
import time
from typing import Any

import numpy as np

from uav_wet.errors import UserError
from uav_wet.fileio import atomic_write, write_json
from uav_wet.marl.inference import normalised_action
from uav_wet.marl.learner import build_learner, RESUMABLE

CHECKPOINT = 'checkpoint.pt'
# Fields of train.Args the controller sets itself (its out folder; resumes by itself; no bar,
# no TensorBoard): not parameters of the node, not --train-param of uav-wet up.
SET_BY_CONTROLLER = ('out', 'resume', 'progress', 'tensorboard')
VERSION_FILE = 'version.json'
PROGRESS = 'progress.csv'


class _Episode:
    """Running statistics of one streamed episode (the episode_* values of VecEnv's info)."""

    def __init__(self, n_devices: int, first_slot: int):
        self.partial = first_slot != 0  # joined mid-episode (restart): no statistics
        self.next_slot = first_slot
        self.hoe_sum = np.zeros(n_devices)
        self.ret = 0.0
        self.all_sat = -1


class StreamTrainer:
    """See the module docstring. ``args`` is an :class:`~uav_wet.marl.train.Args` (its ``out``
    is the run folder); ``publish(data, version)`` sends a weight broadcast; ``params`` (a
    :class:`~uav_wet.params.Params`) replaces loading ``args.params``."""

    def __init__(self, args: Any, experience_path: str | Path,
                 publish: Callable[[bytes, int], None] | None = None, publish_every: int = 10,
                 checkpoint_every_s: float = 30.0, log: Callable[[str], None] = print,
                 command: str | None = None, params: Any = None):
        import torch

        from uav_wet.marl.train import _rewrite_csv, CSV_COLUMNS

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
        self.lr = build_learner(args, command, params)
        self.columns = CSV_COLUMNS
        p = self.lr.params
        self.n_devices, self.n_slots = p.scenario.n_devices, p.scenario.n_slots
        self.threshold = p.energy.device_threshold
        a = self.lr.agent.actor
        self.action_map = (a.max_speed, a.heading_scale, a.speed_map)
        self.n_iter = math.ceil(args.episodes / args.n_envs)
        self.experience_path = Path(experience_path)

        # counters (all in the checkpoint)
        self.global_step = 0  # transitions received
        self.updates = 0
        self.credit = 0.0
        self.version = 0
        self.run = int.from_bytes(os.urandom(4), 'little') & 0x7FFFFFFF or 1
        self.records = 0  # experience-file records this learner holds
        self.iteration = 0
        self.time_before = 0.0
        self.best_score: list[float] | None = None
        self.last_eval: dict[str, float] | None = None
        self.best_eval: dict[str, float] | None = None
        self.done_episodes: list[dict[str, float]] = []  # finished, not yet in a row
        self.episodes: dict[tuple[int, int], _Episode] = {}
        self.sums: dict[str, Any] = {}
        self.n_stat = 0
        self.finished = False
        self.resumed = False
        self.replayed = 0
        self.explore = 'uniform'

        self.out.mkdir(parents=True, exist_ok=True)
        ckpt = self.out / CHECKPOINT
        if ckpt.exists():
            self._load(torch.load(ckpt, weights_only=True, map_location=self.lr.agent.device))
            _rewrite_csv(self.out / PROGRESS, self.iteration)
            self.resumed = True
        else:
            with (self.out / PROGRESS).open('w', newline='') as f:
                csv.DictWriter(f, CSV_COLUMNS).writeheader()
        vfile = self.out / VERSION_FILE
        if vfile.exists():
            try:
                v = json.loads(vfile.read_text())
                if int(v.get('run', -1)) == self.run:
                    self.version = max(self.version, int(v['version']))
            except (ValueError, KeyError, TypeError):
                log(f'{vfile} unreadable; weight versions continue from the checkpoint')
        (self.out / 'config.json').write_text(json.dumps(
            {'args': asdict(args), 'command': command, 'collector': 'ros2 experience stream',
             'params_digest': p.digest(), 'train_params_digest': self.lr.env_params.digest(),
             'obs': self.lr.obs_config.to_dict()}, indent=2) + '\n')
        self._replay_file()
        self.t0 = time.perf_counter()
        self.last_ckpt = time.perf_counter()
        self.explore = 'actor' if self.learning else 'uniform'
        self.publish()

    # -- persistence ------------------------------------------------------------------------------
    def _load(self, ck: dict[str, Any]) -> None:
        import torch

        old = ck['args']
        diff = [k for k, v in asdict(self.args).items()
                if k not in RESUMABLE and old.get(k) != v]
        if diff:
            raise UserError(f'{self.out / CHECKPOINT} was written with other settings: ' +
                            ', '.join(f'{k} ({old.get(k)!r} vs {getattr(self.args, k)!r})'
                                      for k in diff) + '; choose another out folder')
        self.lr.agent.load_checkpoint_state(ck['agent'])
        self.lr.buffer.load_state_dict(ck['buffer'])
        self.lr.explore_rng.bit_generator.state = ck['explore_rng']
        torch.set_rng_state(ck['torch_rng'])
        p = ck['progress']
        for k in ('global_step', 'updates', 'credit', 'version', 'run', 'records', 'iteration',
                  'best_score', 'last_eval', 'best_eval', 'done_episodes'):
            setattr(self, k, p[k])
        self.time_before = p['time_s']

    def checkpoint(self) -> None:
        """Write ``checkpoint.pt`` atomically (the state as of the last record taken in)."""
        import torch

        state = {
            'args': asdict(self.args),
            'agent': self.lr.agent.checkpoint_state(),
            'buffer': self.lr.buffer.state_dict(),
            'explore_rng': self.lr.explore_rng.bit_generator.state,
            'torch_rng': torch.get_rng_state(),
            'progress': {'global_step': self.global_step, 'updates': self.updates,
                         'credit': self.credit, 'version': self.version, 'run': self.run,
                         'records': self.records, 'iteration': self.iteration,
                         'time_s': self.train_s, 'best_score': self.best_score,
                         'last_eval': self.last_eval, 'best_eval': self.best_eval,
                         'done_episodes': self.done_episodes},
        }
        atomic_write(self.out / CHECKPOINT, lambda tmp: torch.save(state, tmp))
        self.last_ckpt = time.perf_counter()

    def maybe_checkpoint(self) -> bool:
        if time.perf_counter() - self.last_ckpt >= self.checkpoint_every_s:
            self.checkpoint()
            return True
        return False

    def _replay_file(self) -> None:
        """Take in the experience file's records after those the checkpoint holds (written by
        the node before a crash or stop, not yet in the checkpoint)."""
        from uav_wet.experience import read_experience

        if not self.experience_path.exists() or self.experience_path.stat().st_size == 0:
            if self.records:
                raise UserError(f'{self.out / CHECKPOINT} holds {self.records} records of '
                                f'{self.experience_path}, which is missing')
            return
        _, recs = read_experience(self.experience_path)
        n = len(recs['slot'])
        if n < self.records:
            raise UserError(f'{self.experience_path} has {n} records but the checkpoint holds '
                            f"{self.records} of it: not the run's experience file")
        if 'device_xy' not in recs:
            raise UserError(f'{self.experience_path} is a version-1 experience file (no device '
                            'positions); training needs version 2')
        todo = {k: v[self.records:] for k, v in recs.items()}
        self.replayed = n - self.records
        self.add_records(todo)
        if self.replayed:
            self.log(f'took in {self.replayed} records of {self.experience_path} written after '
                     'the checkpoint')

    @property
    def train_s(self) -> float:
        start = getattr(self, 't0', None)
        return self.time_before + (time.perf_counter() - start if start is not None else 0.0)

    @property
    def learning(self) -> bool:
        return self.global_step >= self.args.learning_starts

    # -- experience -------------------------------------------------------------------------------
    def add_records(self, recs: dict[str, np.ndarray]) -> None:
        """Take in n experience records (fields of :mod:`uav_wet.experience`, n first)."""
        n = len(recs['slot'])
        if n == 0:
            return
        a_norm = normalised_action(recs['action'], *self.action_map)
        f32 = np.float32
        self.lr.add(recs['obs'].astype(f32), a_norm.astype(f32), recs['reward'].astype(f32),
                    recs['next_obs'].astype(f32), recs['z'].astype(f32),
                    recs['next_z'].astype(f32), recs['terminated'].astype(f32),
                    recs['truncated'].astype(f32), recs['device_xy'].astype(f32))
        was_learning = self.learning
        for j in range(n):
            self.global_step += 1
            self.records += 1
            if self.learning and len(self.lr.buffer) >= self.args.batch_size:
                self.credit += self.lr.updates_per_transition()
            self._episode_stats({k: v[j] for k, v in recs.items()})
        if self.learning and not was_learning:
            self.explore = 'actor'
            self.publish()

    def _episode_stats(self, r: dict[str, np.ndarray]) -> None:
        key = (int(r['run']), int(r['episode']))
        t = int(r['slot'])
        ep = self.episodes.get(key)
        if ep is None:
            ep = self.episodes[key] = _Episode(self.n_devices, t)
        if t != ep.next_slot:
            ep.partial = True  # a slot lost on the way: no statistics for this episode
        ep.next_slot = t + 1
        i = self.n_devices
        nxt = r['next_obs']
        ep.hoe_sum += nxt[0, 2:2 + i]
        ep.ret += float(np.mean(r['reward']))
        sat = nxt[0, 2 + i:2 + 2 * i] >= self.threshold
        if ep.all_sat < 0 and sat.all():
            ep.all_sat = t + 1
        if r['truncated'] > 0 or t + 1 >= self.n_slots:
            del self.episodes[key]
            if not ep.partial:
                self.done_episodes.append({
                    'return': ep.ret, 'h_total': float(ep.hoe_sum[~sat].sum()),
                    'hoe_area': float(ep.hoe_sum.sum()), 'all_satisfied': float(sat.all()),
                    'uav_battery_min': float(nxt[:, 2 + 2 * i].min()),
                    'slots': float(ep.all_sat if ep.all_sat >= 0 else self.n_slots + 1)})
            if len(self.done_episodes) >= self.args.n_envs:
                self._row()
        if len(self.episodes) > 64:  # episodes whose end never came (a world stopped)
            for k in list(self.episodes)[:len(self.episodes) - 32]:
                del self.episodes[k]

    def _row(self) -> None:
        """One progress.csv row per n_envs finished episodes (train's iteration)."""
        eps, self.done_episodes = self.done_episodes[:self.args.n_envs], \
            self.done_episodes[self.args.n_envs:]
        self.iteration += 1
        mean = {k: float(np.mean([e[k] for e in eps])) for k in eps[0]}
        row: dict[str, Any] = {
            'iteration': self.iteration, 'episodes': self.iteration * self.args.n_envs,
            'env_steps': self.global_step, 'updates': self.updates,
            'time_s': round(self.train_s, 2), 'return': mean['return'],
            'h_total': mean['h_total'], 'hoe_area': mean['hoe_area'],
            'all_satisfied': mean['all_satisfied'],
            'uav_battery_min': float(min(e['uav_battery_min'] for e in eps)),
            'slots_to_all_satisfied': float(np.median([e['slots'] for e in eps])),
        }
        for k, v in self.sums.items():
            row[k] = float(v) / max(self.n_stat, 1)
        self.sums, self.n_stat = {}, 0
        limit = self.args.max_minutes > 0 and self.train_s >= 60.0 * self.args.max_minutes
        last = self.iteration >= self.n_iter or limit
        a = self.args
        if (a.eval_every > 0 and self.iteration % a.eval_every == 0) or last:
            from uav_wet.marl.train import eval_score
            self.last_eval = self.lr.evaluate()
            row.update({f'eval_{k}': v for k, v in self.last_eval.items()})
            score = eval_score(self.last_eval)
            if self.best_score is None or score > self.best_score:
                self.best_score, self.best_eval = score, self.last_eval
                self._write_policy(self.out / 'best')
        with (self.out / PROGRESS).open('a', newline='') as f:
            csv.DictWriter(f, self.columns).writerow(row)
        self.log(f'iteration {self.iteration}: {self.iteration * a.n_envs} episodes, '
                 f'{self.updates} updates, return {row["return"]:.2f}, H_total '
                 f'{row["h_total"]:.0f}, all satisfied {row["all_satisfied"]:.2f}'
                 + (f', eval all satisfied {self.last_eval["all_satisfied_rate"]:.2f}'
                    if 'eval_all_satisfied_rate' in row else ''))
        if (a.checkpoint_every > 0 and self.iteration % a.checkpoint_every == 0) or last:
            self._write_policy(self.out / 'policy')
        if last:
            self.finished = True
            self.checkpoint()

    def _write_policy(self, folder: Path) -> None:
        self.lr.write_policy(folder, self.iteration, self.iteration * self.args.n_envs,
                             self.updates, self.train_s, self.last_eval)

    # -- learning ---------------------------------------------------------------------------------
    def owed(self) -> int:
        """Updates the experience so far asks for and that are not done yet."""
        return int(self.credit) if not self.finished else 0

    def work(self, max_updates: int = 1) -> int:
        """Up to ``max_updates`` owed updates (each ``agent.update(buffer.sample(batch))``, as in
        train); broadcasts every ``publish_every`` updates. Returns how many it made."""
        k = 0
        while k < max_updates and self.credit >= 1.0 and not self.finished:
            st = self.lr.agent.update(self.lr.buffer.sample(self.args.batch_size))
            self.credit -= 1.0
            self.updates += 1
            self.n_stat += 1
            k += 1
            for name, v in st.items():
                self.sums[name] = self.sums[name] + v if name in self.sums else v
            if self.updates % self.publish_every == 0:
                self.publish()
        return k

    def publish(self) -> None:
        """Broadcast the current actor as the next version (and record the version)."""
        from uav_wet.marl.weights import encode_weights

        self.version += 1
        config, arrays = self.lr.actor_message_parts(self.updates)
        data = encode_weights(config, arrays, self.version, self.run, self.explore)
        write_json(self.out / VERSION_FILE,
                   {'run': self.run, 'version': self.version, 'updates': self.updates})
        if self.publish_cb is not None:
            self.publish_cb(data, self.version)

    def stats(self) -> dict[str, Any]:
        return {'transitions': self.global_step, 'records': self.records,
                'updates': self.updates, 'owed_updates': self.owed(), 'version': self.version,
                'run': self.run, 'iteration': self.iteration, 'buffer': len(self.lr.buffer),
                'resumed': self.resumed, 'replayed_records': self.replayed,
                'explore': self.explore, 'finished': self.finished,
                'train_s': round(self.train_s, 2)}

    def close(self) -> None:
        """The last checkpoint and policy/ (also after a SIGINT)."""
        self._write_policy(self.out / 'policy')
        self.checkpoint()


__all__ = ['CHECKPOINT', 'PROGRESS', 'SET_BY_CONTROLLER', 'StreamTrainer', 'VERSION_FILE']
