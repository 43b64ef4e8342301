"""The life of a training run, written once: :class:`TrainingRun` owns the run folder.

Both collectors feed one :class:`TrainingRun`: :func:`uav_wet.marl.train.train` (a VecEnv, one
*iteration* = one episode of each of its ``n_envs`` environments) and
:class:`uav_wet.marl.stream.StreamTrainer` (the ROS 2 experience stream). The run holds the
:class:`~uav_wet.marl.learner.Learner` (networks, replay buffer, generators) and everything
around it:

* the run folder ``out``: ``config.json``, ``progress.csv`` (one row per ``n_envs`` finished
  episodes, the columns of :data:`CSV_COLUMNS`), ``imitation.csv`` (DAgger rounds, if any),
  ``tb/`` (TensorBoard), ``checkpoint.pt`` (atomic; loaded with
  ``torch.load(weights_only=True)``), ``policy/`` (the latest actor) and ``best/`` (the actor
  with the best periodic evaluation);
* resuming: a checkpoint holds the networks, optimiser, buffers, every generator, the counters,
  the update credit and the collector's own state (:attr:`collector_state`), so that a resumed
  run equals an uninterrupted one; settings that would change the computation must match;
* the update credit (``updates_per_step`` per vector step of ``n_envs`` transitions, once
  ``learning_starts`` transitions are in and a batch is stored) and the updates themselves;
* episode statistics into rows, the periodic deterministic evaluation (the deployed actor,
  :meth:`Learner.evaluate`), ``best/``, ``policy/``, checkpoints and the time limit.
"""
from __future__ import annotations

from collections.abc import Callable
import csv
from dataclasses import asdict
import json
import math
from pathlib import Path
import time
from typing import Any

import numpy as np

from uav_wet.act.checksum import check_file_digest, write_with_digest
from uav_wet.errors import UserError
from uav_wet.marl.learner import build_learner, EVAL_KEYS
from uav_wet.marl.settings import Args, RESUMABLE

CHECKPOINT = 'checkpoint.pt'
PROGRESS = 'progress.csv'
IMITATION = 'imitation.csv'

CSV_COLUMNS = [
    'iteration', 'episodes', 'env_steps', 'updates', 'time_s',
    'return', 'h_total', 'hoe_area', 'all_satisfied', 'uav_battery_min', 'collisions',
    'out_of_area', 'slots_to_all_satisfied',
    'q_loss', 'v_loss', 'actor_loss', 'alpha_loss', 'alpha', 'entropy', 'q_mean', 'qg_loss',
    'vg_loss', *(f'eval_{k}' for k in EVAL_KEYS), 'bc_loss', 'cql_gap', 'kl_prior', 'kl_beta',
]
IMITATION_COLUMNS = ['round', 'states', 'updates', 'time_s', 'loss', 'accuracy',
                     *(f'eval_{k}' for k in EVAL_KEYS)]


def eval_score(summary: dict[str, float], dynamic: bool = False) -> list[float]:
    """Order of evaluations for ``best/``: every device and every battery constraint met, then
    the smaller HoE area (compared as lists). With demand that changes (``dynamic``: devices
    fall below B^thr again, so "all satisfied at T" is luck of the last slots) every battery
    constraint met, then the smaller HoE area over the episode, the objective there."""
    if dynamic:
        return [round(summary['battery_constraint_rate'], 6), -summary['hoe_area_mean']]
    return [round(summary['all_satisfied_rate'] * summary['battery_constraint_rate'], 6),
            -summary['hoe_area_mean']]


def _rewrite_csv(path: Path, columns: list[str], key: str, last: int) -> None:
    """Keep the header and the rows up to ``last`` of ``key`` (a resumed run rewrites the
    rest)."""
    if not path.exists():
        return
    with path.open(newline='') as f:
        rows = [r for r in csv.DictReader(f) if int(r[key]) <= last]
    with path.open('w', newline='') as f:
        w = csv.DictWriter(f, columns, extrasaction='ignore')
        w.writeheader()
        w.writerows(rows)


class TrainingRun:
    """One training run in its folder (see the module docstring).

    ``resume``: True continues the run in ``args.out`` from its checkpoint (``train --resume``),
    False starts a new one there (refused if a checkpoint exists), None does whichever applies
    (the controller, which restarts by itself). ``checkpoint_rows``: write the checkpoint with
    ``policy/`` every ``checkpoint_every`` rows (train; the stream checkpoints on a clock).
    ``collector_state`` returns the collector's part of a checkpoint; what the loaded checkpoint
    held of it is :attr:`extra`.
    """

    def __init__(self, args: Args, command: str | None = None, params: Any = None, *,
                 collector: str = 'vecenv', resume: bool | None = False,
                 checkpoint_rows: bool = True, log: Callable[[str], None] = print):
        import torch

        self.args = args
        self.out = Path(args.out)
        self.log = log
        self.checkpoint_rows = checkpoint_rows
        self.collector_state: Callable[[], dict[str, Any]] = dict
        self.on_row: Callable[[dict[str, Any]], None] | None = None  # after each progress row
        ckpt = self.out / CHECKPOINT
        if resume is True and not ckpt.exists():
            raise UserError(f'--resume: no checkpoint at {ckpt}')
        if resume is False and ckpt.exists():
            raise UserError(f'{self.out} already holds a run (checkpoint.pt); pass --resume to '
                            f'continue it or choose another --out')
        self.lr = build_learner(args, command, params)
        self.n_iter = math.ceil(args.episodes / args.n_envs)
        self.iteration = 0
        self.global_step = 0
        self.updates = 0
        self.credit = 0.0
        self.time_before = 0.0
        self.best_score: list[float] | None = None
        self.last_eval: dict[str, float] | None = None
        self.best_eval: dict[str, float] | None = None
        self.pending: list[dict[str, float]] = []  # finished episodes not yet in a row
        self.sums: dict[str, Any] = {}
        self.n_stat = 0
        self.finished = False
        self.stopped_by_time = False
        self.extra: dict[str, Any] = {}
        self.resumed = ckpt.exists()
        self.out.mkdir(parents=True, exist_ok=True)
        if self.resumed:
            check_file_digest(ckpt)
            try:
                ck = torch.load(ckpt, weights_only=True, map_location=self.lr.agent.device)
                self._load(ck)
            except UserError:
                raise
            except Exception as exc:  # noqa: BLE001 (any damage: one line, not a traceback)
                raise UserError(f'checkpoint {str(ckpt)!r} is unreadable or incomplete '
                                f'({type(exc).__name__}: {str(exc)[:200]})') from None
            _rewrite_csv(self.out / PROGRESS, CSV_COLUMNS, 'iteration', self.iteration)
            _rewrite_csv(self.out / IMITATION, IMITATION_COLUMNS, 'round',
                         int(self.extra.get('imitation_rounds', 0)))
        else:
            with (self.out / PROGRESS).open('w', newline='') as f:
                csv.DictWriter(f, CSV_COLUMNS).writeheader()
        lr = self.lr
        (self.out / 'config.json').write_text(json.dumps(
            {'args': asdict(args), 'command': command, 'collector': collector,
             'params_digest': lr.params.digest(), 'train_params_digest': lr.env_params.digest(),
             'obs': lr.obs_config.to_dict()}, indent=2) + '\n')
        self.writer = None
        if args.tensorboard:
            from torch.utils.tensorboard import SummaryWriter
            self.writer = SummaryWriter(str(self.out / 'tb'),
                                        purge_step=self.iteration + 1 if self.resumed else None)
        self.t0 = time.perf_counter()

    # -- clock and state ------------------------------------------------------------------------
    @property
    def train_s(self) -> float:
        return self.time_before + (time.perf_counter() - self.t0)

    @property
    def learning(self) -> bool:
        return self.global_step >= self.args.learning_starts

    @property
    def time_up(self) -> bool:
        return self.args.max_minutes > 0 and self.train_s >= 60.0 * self.args.max_minutes

    # -- experience and updates -----------------------------------------------------------------
    def add_step(self, *transition: Any, option: Any = None, t: Any = None,
                 shaped: bool = False) -> None:
        """One vector step of ``n_envs`` transitions (the VecEnv collector): stored, and
        ``updates_per_step`` updates owed once learning."""
        self.lr.add(*transition, option=option, t=t, shaped=shaped)
        self.global_step += len(transition[2])
        if self.learning and len(self.lr.buffer) >= self.args.batch_size:
            self.credit += self.args.updates_per_step

    def add_stream(self, *transition: Any, option: Any = None, t: Any = None) -> None:
        """n single transitions of a stream: ``updates_per_step / n_envs`` owed per transition
        once learning (train's ratio)."""
        self.lr.add(*transition, option=option, t=t)
        for _ in range(len(transition[2])):
            self.global_step += 1
            if self.learning and len(self.lr.buffer) >= self.args.batch_size:
                self.credit += self.lr.updates_per_transition()

    def owed(self) -> int:
        """Updates the experience so far asks for and that are not made yet."""
        return int(self.credit) if not self.finished else 0

    def learn(self, max_updates: float = math.inf,
              after: Callable[[int], None] | None = None) -> int:
        """Up to ``max_updates`` owed updates (Algorithm 1, lines 9-19); ``after(updates)``
        runs after each. Returns how many were made."""
        k = 0
        while k < max_updates and self.credit >= 1.0 and not self.finished:
            st = self.lr.agent.update(self.lr.sample())
            self.credit -= 1.0
            self.updates += 1
            self.n_stat += 1
            k += 1
            for name, v in st.items():
                self.sums[name] = self.sums[name] + v if name in self.sums else v
            if after is not None:
                after(self.updates)
        return k

    # -- episodes, rows, evaluation ------------------------------------------------------------
    def end_episodes(self, episodes: list[dict[str, float]]) -> list[dict[str, Any]]:
        """Take in finished episodes' statistics (``return``, ``h_total``, ``hoe_area``,
        ``all_satisfied``, ``uav_battery_min``, ``slots`` and, where known, ``collisions`` and
        ``out_of_area``); every ``n_envs`` of them make a row. Returns the rows written."""
        self.pending += episodes
        rows = []
        while len(self.pending) >= self.args.n_envs and not self.finished:
            eps, self.pending = self.pending[:self.args.n_envs], self.pending[self.args.n_envs:]
            rows.append(self._row(eps))
        return rows

    def _row(self, eps: list[dict[str, float]]) -> dict[str, Any]:
        a = self.args
        self.iteration += 1
        train_s = self.train_s
        row: dict[str, Any] = {
            'iteration': self.iteration, 'episodes': self.iteration * a.n_envs,
            'env_steps': self.global_step, 'updates': self.updates, 'time_s': round(train_s, 2),
            'return': float(np.mean([e['return'] for e in eps])),
            'h_total': float(np.mean([e['h_total'] for e in eps])),
            'hoe_area': float(np.mean([e['hoe_area'] for e in eps])),
            'all_satisfied': float(np.mean([e['all_satisfied'] for e in eps])),
            'uav_battery_min': float(min(e['uav_battery_min'] for e in eps)),
            'slots_to_all_satisfied': float(np.median([e['slots'] for e in eps])),
        }
        for k in ('collisions', 'out_of_area'):
            if all(k in e for e in eps):
                row[k] = float(np.mean([e[k] for e in eps]))
        for k, v in self.sums.items():
            row[k] = float(v) / max(self.n_stat, 1)
        self.sums, self.n_stat = {}, 0
        limit = self.time_up
        last = self.iteration >= self.n_iter or limit
        if (a.eval_every > 0 and self.iteration % a.eval_every == 0) or last:
            self._evaluate_into(row, train_s)
        with (self.out / PROGRESS).open('a', newline='') as f:
            csv.DictWriter(f, CSV_COLUMNS).writerow(row)
        if self.writer is not None:
            for k, v in row.items():
                if k != 'iteration':
                    self.writer.add_scalar(k if k.startswith('eval_') else f'train/{k}', v,
                                           self.iteration)
        if (a.checkpoint_every > 0 and self.iteration % a.checkpoint_every == 0) or last:
            self.write_policy(self.out / 'policy')
            if self.checkpoint_rows:
                self.checkpoint()
        if last:
            self.finished = True
            self.stopped_by_time = limit and self.iteration < self.n_iter
            if not self.checkpoint_rows:
                self.checkpoint()
        if self.on_row is not None:
            self.on_row(row)
        return row

    def _evaluate_into(self, row: dict[str, Any], train_s: float) -> None:
        self.last_eval = self.lr.evaluate()
        row.update({f'eval_{k}': v for k, v in self.last_eval.items()})
        score = eval_score(self.last_eval, self.lr.params.dynamics.enabled)
        if self.best_score is None or score > self.best_score:
            self.best_score, self.best_eval = score, self.last_eval
            self.write_policy(self.out / 'best')

    def write_policy(self, folder: Path) -> None:
        self.lr.write_policy(folder, self.iteration, self.iteration * self.args.n_envs,
                             self.updates, self.train_s, self.last_eval)

    def log_imitation(self, row: dict[str, Any]) -> None:
        """One ``imitation.csv`` row (a DAgger round), evaluated like a progress row."""
        path = self.out / IMITATION
        new = not path.exists()
        with path.open('a', newline='') as f:
            w = csv.DictWriter(f, IMITATION_COLUMNS)
            if new:
                w.writeheader()
            w.writerow(row)
        if self.writer is not None:
            for k, v in row.items():
                if k != 'round':
                    self.writer.add_scalar(f'imitation/{k}', v, row['round'])

    # -- persistence ----------------------------------------------------------------------------
    def _load(self, ck: dict[str, Any]) -> None:
        import torch

        old = ck['args']
        diff = [k for k, v in asdict(self.args).items()
                if k not in RESUMABLE and old.get(k) != v]
        if diff:
            raise UserError(f'{self.out / CHECKPOINT} was written with other settings; these '
                            "differ from the checkpoint's: " +
                            ', '.join(f'{k} ({old.get(k)!r} vs {getattr(self.args, k)!r})'
                                      for k in diff) + ' (resume with the same settings or '
                            'choose another out folder)')
        lr = self.lr
        lr.agent.load_checkpoint_state(ck['agent'])
        lr.buffer.load_state_dict(ck['buffer'])
        if lr.demo_buffer is not None:
            lr.demo_buffer.load_state_dict(ck['demo_buffer'])
        lr.explore_rng.bit_generator.state = ck['explore_rng']
        torch.set_rng_state(ck['torch_rng'])
        if ck.get('cuda_rng') is not None:
            torch.cuda.set_rng_state(ck['cuda_rng'], lr.agent.device)
        p = ck['progress']
        for k in ('iteration', 'global_step', 'updates', 'credit', 'best_score', 'last_eval',
                  'best_eval', 'pending'):
            setattr(self, k, p[k])
        self.time_before = p['time_s']
        self.extra = ck.get('collector', {})

    def checkpoint(self) -> None:
        """Write ``checkpoint.pt`` atomically."""
        import torch

        lr = self.lr
        state = {
            'args': asdict(self.args),
            'agent': lr.agent.checkpoint_state(),
            'buffer': lr.buffer.state_dict(),
            'demo_buffer': lr.demo_buffer.state_dict() if lr.demo_buffer is not None else None,
            'explore_rng': lr.explore_rng.bit_generator.state,
            'torch_rng': torch.get_rng_state(),
            'cuda_rng': torch.cuda.get_rng_state(lr.agent.device)
            if lr.agent.device.type == 'cuda' else None,
            'progress': {'iteration': self.iteration, 'global_step': self.global_step,
                         'updates': self.updates, 'credit': self.credit,
                         'time_s': self.train_s, 'best_score': self.best_score,
                         'last_eval': self.last_eval, 'best_eval': self.best_eval,
                         'pending': self.pending},
            'collector': self.collector_state(),
        }
        write_with_digest(self.out / CHECKPOINT, lambda tmp: torch.save(state, tmp))

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None

    def summary(self) -> dict[str, Any]:
        a = self.args
        return {'out': str(self.out), 'method': a.method, 'recipe': a.recipe,
                'iterations': self.iteration, 'episodes': self.iteration * a.n_envs,
                'env_steps': self.global_step, 'updates': self.updates,
                'training_time_s': round(self.train_s, 1),
                'stopped_by_time_limit': self.stopped_by_time, 'last_eval': self.last_eval,
                'best_eval': self.best_eval, 'policy': str(self.out / 'policy'),
                'best': str(self.out / 'best')}


__all__ = ['CHECKPOINT', 'CSV_COLUMNS', 'IMITATION', 'IMITATION_COLUMNS', 'PROGRESS',
           'TrainingRun', 'eval_score']
