"""``uav-wet train``: MAGRL (or one of its ablations) on a scenario, from top to bottom in
:func:`train`.

Collection runs ``n_envs`` environments of :class:`~uav_wet.sim.VecEnv` in lockstep: they start
together and end together at T, so one *iteration* is one episode of every environment. Each
vector step stores n_envs joint transitions (o, a, r, o', Z, Z', flags, device positions) and
makes ``updates_per_step`` MAGRL updates (Algorithm 1, lines 9-19; lines 1-8 per iteration).

A run folder ``--out`` holds ``progress.csv`` (one row per iteration, evaluation columns filled
every ``eval_every``), ``tb/`` (TensorBoard), ``config.json``, ``checkpoint.pt`` (atomic; loaded
with ``torch.load(weights_only=True)``), ``policy/`` (the latest actor) and ``best/`` (the actor
with the best periodic evaluation). ``--resume`` continues a run exactly where its checkpoint
left it, random generators included, so an interrupted run equals an uninterrupted one.
"""
from __future__ import annotations

import argparse
import ast
import csv
from dataclasses import asdict, dataclass, fields
import inspect
import json
import math
from pathlib import Path
import shlex
import sys
import time
from typing import Any

import numpy as np

from uav_wet.errors import UserError
from uav_wet.fileio import atomic_write
from uav_wet.marl.learner import build_learner, RESUMABLE

HELP = 'Train MAGRL or an ablation (magrl-hoe, magrl-g, magrl-hoe-g) on a scenario.'


@dataclass
class Args:
    """Every setting of a training run; the paper's values are the defaults where it gives them."""

    params: str = 'params/paper_test.yaml'
    """scenario parameter file (ROS 2 format)"""
    method: str = 'magrl'
    """magrl | magrl-hoe (reward without HoE) | magrl-g (no global critic) | magrl-hoe-g"""
    out: str = 'runs/magrl'
    """run folder: logs, checkpoint, policy/ and best/"""
    seed: int = 0
    """seed of the environments, networks, exploration and replay sampling"""
    episodes: int = 2000
    """training episodes over all environments (rounded up to a multiple of n_envs)"""
    n_envs: int = 8
    """environments stepped together for collection"""
    updates_per_step: float = 1.0
    """MAGRL updates per vector step (fractions accumulate)"""
    learning_starts: int = 2000
    """transitions collected with uniformly random actions before the first update"""
    train_xi0: float = -1.0
    """training-reward weight xi0 of the charging term, eq. (9) (-1: the parameter file's)"""
    train_xi2: float = -1.0
    """training-reward weight xi2 of the battery term, eq. (10) (-1: the parameter file's)"""
    gamma: float = 0.985
    """discount factor (paper Table II)"""
    epsilon: float = 0.8
    """weight of the local target in y_Lj, eq. (15) (paper Table II; 1 for the -g methods)"""
    tau: float = 0.999
    """soft-update weight of the old target, phi1 <- tau phi1 + (1 - tau) phi0 (paper)"""
    buffer_size: int = 2 ** 17
    """replay buffer capacity in joint transitions (paper Table II)"""
    batch_size: int = 128
    """mini-batch size (paper Table II)"""
    lr: float = 2e-4
    """learning rate of the critics (paper Sec. V)"""
    actor_lr: float = 3e-4
    """learning rate of Actor_L (paper Sec. V)"""
    alpha_lr: float = 2e-4
    """learning rate of the temperatures (paper Table II)"""
    init_alpha: float = 0.05
    """initial temperature of every UAV (paper silent)"""
    target_entropy: float = -3.0
    """SAC target entropy, -dim(A) (MODEL.md; the paper's |s_u| diverges)"""
    width: int = 256
    """hidden width of the local networks (paper: 256)"""
    depth: int = 4
    """linear layers of the local networks (paper: 4)"""
    att_dim: int = 64
    """value width of the global attention block (paper silent)"""
    global_hidden: int = 256
    """hidden FC width of the global networks (paper silent)"""
    heading_scale: float = 1.0
    """actor heading = wrap(k pi a): 1 maps [-1, 1] onto [-pi, pi]; 2 keeps west unsaturated"""
    speed_map: str = 'affine'
    """actor speed: affine ([0, V_max]) | relu (V_max max(a, 0)) | cartesian (v = V_max a0, a1)"""
    shaping_k: float = 0.0
    """training-only shaping g Phi(s') - Phi(s), Phi = -k (n_unsat + c deficit + d_u / diag)"""
    shaping_gamma: float = -1.0
    """g of the shaping: -1 = gamma (Ng et al. 1999, policy-invariant); 1 = progress reward"""
    shaping_charge: float = 0.0
    """c: weight of the summed device deficit max(1 - B_i / B^thr, 0) in the shaping Phi"""
    obs_mode: str = 'device_xy'
    """actor input: device_xy (s_u plus relative device positions) | paper (s_u only)"""
    near_scale: float = 10.0
    """metres of the tanh(dx / near_scale) device-offset feature (device_xy mode)"""
    eval_every: int = 10
    """iterations between deterministic evaluations (0: only at the end)"""
    eval_episodes: int = 20
    """evaluation episodes, seeds eval_seed, eval_seed + 1, ..."""
    eval_seed: int = 1_000_000
    """first evaluation seed (kept apart from the usual test seeds 0..99)"""
    checkpoint_every: int = 10
    """iterations between checkpoints (0: only at the end)"""
    resume: bool = False
    """continue the run in --out from its checkpoint"""
    max_minutes: float = 0.0
    """stop (checkpoint and policy written) after this much training time; 0: no limit"""
    device: str = 'cpu'
    """torch device of the learner (cpu, cuda)"""
    threads: int = 1
    """torch CPU threads (0: torch's default; 1 is fastest on a shared 2-core machine)"""
    tensorboard: bool = True
    """write TensorBoard logs to OUT/tb"""
    progress: bool = True
    """show a tqdm progress bar"""


CSV_COLUMNS = [
    'iteration', 'episodes', 'env_steps', 'updates', 'time_s',
    'return', 'h_total', 'hoe_area', 'all_satisfied', 'uav_battery_min', 'collisions',
    'out_of_area', 'slots_to_all_satisfied',
    'q_loss', 'v_loss', 'actor_loss', 'alpha_loss', 'alpha', 'entropy', 'q_mean', 'qg_loss',
    'vg_loss',
    'eval_all_satisfied_rate', 'eval_battery_constraint_rate', 'eval_h_total_mean',
    'eval_hoe_area_mean', 'eval_return_mean', 'eval_slots_to_all_satisfied_median',
    'eval_uav_battery_final_min',
]


def field_help() -> dict[str, str]:
    """The one-line docstring under each :class:`Args` field (CleanRL's convention)."""
    tree = ast.parse(inspect.getsource(Args))
    body = tree.body[0].body
    out = {}
    for prev, node in zip(body, body[1:]):
        if isinstance(prev, ast.AnnAssign) and isinstance(node, ast.Expr) and \
                isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
            out[prev.target.id] = node.value.value
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """One flag per :class:`Args` field (``--batch-size`` for ``batch_size``)."""
    helps = field_help()
    for f in fields(Args):
        flag = '--' + f.name.replace('_', '-')
        default = f.default
        if f.type in ('bool', bool):
            parser.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction,
                                default=default, help=helps.get(f.name, ''))
        else:
            typ = {'int': int, 'float': float, 'str': str}.get(str(f.type), str)
            parser.add_argument(flag, dest=f.name, type=typ, default=default,
                                metavar=f.name.upper(),
                                help=f'{helps.get(f.name, "")} (default: {default})')


def run(ns: argparse.Namespace) -> int:
    args = Args(**{f.name: getattr(ns, f.name) for f in fields(Args)})
    summary = train(args, command=shlex.join(['uav-wet', *sys.argv[1:]]))
    print(json.dumps(summary, indent=2))
    return 0


# -- evaluation ---------------------------------------------------------------------------------
def evaluate_agent(agent: Any, params: Any, seeds: list[int]) -> dict[str, float]:
    """Deterministic roll-outs of ``agent`` from the initial conditions of ``seeds`` (those of
    ``uav-wet evaluate``), summarised as in CONTRACTS.md (means; the median counts an episode
    that never satisfies every device as T + 1)."""
    from uav_wet.sim import initial_condition, VecEnv
    from uav_wet.sim.model import InitialCondition

    ics = [initial_condition(params, s) for s in seeds]
    init = InitialCondition(*(np.stack([getattr(ic, k) for ic in ics])
                              for k in InitialCondition._fields))
    env = VecEnv(params, len(seeds), auto_reset=False)
    obs = env.reset(init=init)
    t_max = params.scenario.n_slots
    info: dict[str, Any] = {}
    for _ in range(t_max):
        action, _ = agent.act(obs, env.device_xy, deterministic=True)
        obs, _, _, _, info = env.step(action)
    all_sat = info['satisfied'].all(axis=1)
    battery_ok = (info['uav_battery'] >= params.energy.uav_battery_min).all(axis=1)
    slots = np.where(info['slots_to_all_satisfied'] >= 0, info['slots_to_all_satisfied'],
                     t_max + 1)
    return {
        'all_satisfied_rate': float(all_sat.mean()),
        'battery_constraint_rate': float(battery_ok.mean()),
        'h_total_mean': float(info['h_total'].mean()),
        'hoe_area_mean': float(info['hoe_area'].mean()),
        'return_mean': float(info['episode_return'].mean()),
        'slots_to_all_satisfied_median': float(np.median(slots)),
        'uav_battery_final_min': float(info['uav_battery'].min()),
    }


def eval_score(summary: dict[str, float]) -> list[float]:
    """Order of evaluations for ``best/``: every device and every battery constraint met, then
    the smaller HoE area (compared as lists)."""
    return [round(summary['all_satisfied_rate'] * summary['battery_constraint_rate'], 6),
            -summary['hoe_area_mean']]


# -- files --------------------------------------------------------------------------------------
def _atomic_torch_save(obj: Any, path: Path) -> None:
    import torch

    atomic_write(path, lambda tmp: torch.save(obj, tmp))


def _rewrite_csv(path: Path, last_iteration: int) -> None:
    """Keep the header and the rows up to ``last_iteration`` (a resumed run rewrites the rest)."""
    if not path.exists():
        return
    with path.open(newline='') as f:
        rows = [r for r in csv.DictReader(f) if int(r['iteration']) <= last_iteration]
    with path.open('w', newline='') as f:
        w = csv.DictWriter(f, CSV_COLUMNS)
        w.writeheader()
        w.writerows(rows)


# -- training -----------------------------------------------------------------------------------
def train(args: Args, command: str | None = None) -> dict[str, Any]:
    """Train per ``args``; returns a summary (iterations, updates, time, evaluations, paths)."""
    import torch
    from tqdm import tqdm

    from uav_wet.sim import VecEnv

    # -- set-up: the learner (checks, networks, buffer; shared with the ROS 2 controller) -------
    out = Path(args.out)
    ckpt_path = out / 'checkpoint.pt'
    csv_path = out / 'progress.csv'
    lr = build_learner(args, command)
    params, env_params, eval_params = lr.params, lr.env_params, lr.eval_params
    agent, buffer, explore_rng, obs_cfg = lr.agent, lr.buffer, lr.explore_rng, lr.obs_config
    eval_seeds = lr.eval_seeds
    s = params.scenario
    n_iter = math.ceil(args.episodes / args.n_envs)
    if args.resume and not ckpt_path.exists():
        raise UserError(f'--resume: no checkpoint at {ckpt_path}')
    if not args.resume and ckpt_path.exists():
        raise UserError(f'{out} already holds a run (checkpoint.pt); pass --resume to continue '
                        f'it or choose another --out')
    out.mkdir(parents=True, exist_ok=True)
    env = VecEnv(env_params, args.n_envs, seed=lr.env_seed, auto_reset=False)

    shaping = lr.shaping  # training reward only; episode statistics stay the paper's
    potential = lr.potential

    start_iter, global_step, n_updates, credit, time_before = 0, 0, 0, 0.0, 0.0
    best_score: list[float] | None = None
    last_eval: dict[str, float] | None = None
    best_eval: dict[str, float] | None = None
    if args.resume:
        ck = torch.load(ckpt_path, weights_only=True, map_location=args.device)
        old = ck['args']
        diff = [k for k, v in asdict(args).items() if k not in RESUMABLE and old.get(k) != v]
        if diff:
            raise UserError("--resume: these settings differ from the checkpoint's: " +
                            ', '.join(f'{k} ({old.get(k)!r} vs {getattr(args, k)!r})'
                                      for k in diff))
        agent.load_checkpoint_state(ck['agent'])
        buffer.load_state_dict(ck['buffer'])
        explore_rng.bit_generator.state = ck['explore_rng']
        env.rng.bit_generator.state = ck['env_rng']
        torch.set_rng_state(ck['torch_rng'])
        if ck.get('cuda_rng') is not None:
            torch.cuda.set_rng_state(ck['cuda_rng'], agent.device)
        p = ck['progress']
        start_iter, global_step, n_updates = p['iteration'], p['global_step'], p['updates']
        credit, time_before = p['credit'], p['time_s']
        best_score, last_eval, best_eval = p['best_score'], p['last_eval'], p['best_eval']
        _rewrite_csv(csv_path, start_iter)
    else:
        with csv_path.open('w', newline='') as f:
            csv.DictWriter(f, CSV_COLUMNS).writeheader()
    (out / 'config.json').write_text(json.dumps(
        {'args': asdict(args), 'command': command, 'params_digest': params.digest(),
         'train_params_digest': env_params.digest(), 'obs': obs_cfg.to_dict()}, indent=2) + '\n')

    writer = None
    if args.tensorboard:
        from torch.utils.tensorboard import SummaryWriter
        writer = SummaryWriter(str(out / 'tb'), purge_step=start_iter + 1 if args.resume else None)

    def write_policy(folder: Path, iteration: int, train_s: float,
                     ev: dict[str, float] | None) -> None:
        lr.write_policy(folder, iteration, iteration * args.n_envs, n_updates, train_s, ev)

    def checkpoint(iteration: int, train_s: float) -> None:
        _atomic_torch_save({
            'args': asdict(args),
            'agent': agent.checkpoint_state(),
            'buffer': buffer.state_dict(),
            'explore_rng': explore_rng.bit_generator.state,
            'env_rng': env.rng.bit_generator.state,
            'torch_rng': torch.get_rng_state(),
            'cuda_rng': torch.cuda.get_rng_state(agent.device)
            if agent.device.type == 'cuda' else None,
            'progress': {'iteration': iteration, 'global_step': global_step,
                         'updates': n_updates, 'credit': credit, 'time_s': train_s,
                         'best_score': best_score, 'last_eval': last_eval,
                         'best_eval': best_eval},
        }, ckpt_path)

    # -- the loop: one iteration = one episode of every environment (Algorithm 1, line 2) ---------
    t0 = time.perf_counter()
    bar = tqdm(total=n_iter, initial=start_iter, disable=not args.progress, unit='it',
               desc=f'{args.method} {Path(args.params).stem}', dynamic_ncols=True)
    iteration = start_iter
    stopped_early = False
    for iteration in range(start_iter + 1, n_iter + 1):
        obs = env.reset()  # line 3: fresh UAV / device positions and batteries
        z = env.similarity()  # line 4
        dev = env.device_xy.copy()  # constant within the episode
        phi = potential(obs, dev) if shaping else None  # Phi(s), carried to the next slot
        sums: dict[str, Any] = {}
        n_stat = 0
        info: dict[str, Any] = {}
        for _ in range(s.n_slots):  # line 5
            if global_step < args.learning_starts:
                action, a_norm = lr.uniform_action(args.n_envs)
            else:
                action, a_norm = agent.act(obs, dev)  # line 6
            next_obs, reward, terminated, truncated, info = env.step(action)  # line 7
            next_z = info['similarity']
            if shaping:
                phi_next = potential(next_obs, dev)
                reward = lr.shaped(reward, phi, phi_next)
                phi = phi_next
            buffer.add(obs, a_norm, reward, next_obs, z, next_z, terminated, truncated,
                       dev)  # line 8
            obs, z = next_obs, next_z
            global_step += args.n_envs
            if global_step >= args.learning_starts and len(buffer) >= args.batch_size:
                credit += args.updates_per_step
                while credit >= 1.0:  # lines 9-19
                    st = agent.update(buffer.sample(args.batch_size))
                    credit -= 1.0
                    n_updates += 1
                    n_stat += 1
                    for k, v in st.items():
                        sums[k] = sums[k] + v if k in sums else v
        train_s = time_before + (time.perf_counter() - t0)

        # -- per-iteration statistics (means over the n_envs finished episodes) -------------------
        ep = info
        slots = np.where(ep['slots_to_all_satisfied'] >= 0, ep['slots_to_all_satisfied'],
                         s.n_slots + 1)
        row: dict[str, Any] = {
            'iteration': iteration, 'episodes': iteration * args.n_envs,
            'env_steps': global_step, 'updates': n_updates, 'time_s': round(train_s, 2),
            'return': float(ep['episode_return'].mean()),
            'h_total': float(ep['h_total'].mean()),
            'hoe_area': float(ep['hoe_area'].mean()),
            'all_satisfied': float(ep['satisfied'].all(axis=1).mean()),
            'uav_battery_min': float(ep['uav_battery'].min()),
            'collisions': float(ep['collisions'].mean()),
            'out_of_area': float(ep['out_of_area'].mean()),
            'slots_to_all_satisfied': float(np.median(slots)),
        }
        for k, v in sums.items():
            row[k] = float(v) / n_stat
        limit_hit = args.max_minutes > 0 and train_s >= 60.0 * args.max_minutes
        last = iteration == n_iter or limit_hit
        if (args.eval_every > 0 and iteration % args.eval_every == 0) or last:
            last_eval = evaluate_agent(agent, eval_params, eval_seeds)
            row.update({f'eval_{k}': v for k, v in last_eval.items()})
            score = eval_score(last_eval)
            if best_score is None or score > best_score:
                best_score, best_eval = score, last_eval
                write_policy(out / 'best', iteration, train_s, last_eval)
        with csv_path.open('a', newline='') as f:
            csv.DictWriter(f, CSV_COLUMNS).writerow(row)
        if writer is not None:
            for k, v in row.items():
                if k != 'iteration':
                    writer.add_scalar(k if k.startswith('eval_') else f'train/{k}', v, iteration)
        post = {'R': f'{row["return"]:.2f}', 'H': f'{row["h_total"]:.0f}',
                'sat': f'{row["all_satisfied"]:.2f}'}
        if last_eval is not None:
            post['eval_sat'] = f'{last_eval["all_satisfied_rate"]:.2f}'
        bar.set_postfix(post, refresh=False)
        bar.update(1)
        if args.checkpoint_every > 0 and iteration % args.checkpoint_every == 0 or last:
            write_policy(out / 'policy', iteration, train_s, last_eval)
            checkpoint(iteration, train_s)
        if limit_hit and iteration < n_iter:
            stopped_early = True
            break
    bar.close()
    if writer is not None:
        writer.close()
    train_s = time_before + (time.perf_counter() - t0)
    return {'out': str(out), 'method': args.method, 'iterations': iteration,
            'episodes': iteration * args.n_envs, 'env_steps': global_step,
            'updates': n_updates, 'training_time_s': round(train_s, 1),
            'stopped_by_time_limit': stopped_early, 'last_eval': last_eval,
            'best_eval': best_eval, 'policy': str(out / 'policy'), 'best': str(out / 'best')}


__all__ = ['Args', 'CSV_COLUMNS', 'add_arguments', 'evaluate_agent', 'run', 'train']
