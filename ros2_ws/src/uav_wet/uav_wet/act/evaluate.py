"""``uav-wet evaluate``: run a policy (a trained actor or a baseline) over seeded episodes.

All N episodes run batched in one float64 :class:`~uav_wet.sim.VecEnv` without auto-reset;
episode k starts from :func:`~uav_wet.sim.model.initial_condition` of seed S + k, the same draw
the ROS 2 world node uses for its ``seed`` parameter. JSON layout: docs/interfaces.md.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from uav_wet.errors import UserError
from uav_wet.params import Params
from uav_wet.sim.model import initial_condition, InitialCondition
from uav_wet.sim.vec_env import VecEnv

# Per-slot arrays of a recorded roll-out, episode dimension first (the OUT.npz layout of
# `uav-wet replay` with a leading episode axis, plus the device positions).
RECORD_KEYS = ('uav_xy', 'uav_battery', 'device_battery', 'harvested', 'hoe', 'wet', 'reward',
               'penalty', 'device_xy')


def resolve_policy(spec: Any, params: Params, seed: int = 0, allow_change: bool = False):
    """A policy object from a baseline name, a path to a trained policy, or a policy object.

    Paths go to ``uav_wet.act.policy_files.load_policy(path, params)`` (imported only here, so the
    baselines work without torch); ``allow_change`` lets it run outside its scenario (see there).
    Raises :class:`UserError` for anything unusable.
    """
    from uav_wet.act.baselines import BASELINES, make_baseline

    if not isinstance(spec, (str, os.PathLike)):
        if not (callable(getattr(spec, 'act', None)) and callable(getattr(spec, 'reset', None))):
            raise UserError(f'policy {spec!r} has no act(obs, device_xy, t) and reset(n_envs)')
        return spec
    text = os.fspath(spec)
    if text in BASELINES:
        return make_baseline(text, params, seed)
    if not Path(text).exists():
        raise UserError(f'policy {text!r} is neither a baseline ({", ".join(BASELINES)}) nor an '
                        'existing policy file or folder')
    try:
        from uav_wet.act.policy_files import load_policy
    except ImportError as exc:
        raise UserError(f'cannot load trained policy {text!r}: {exc} (the baselines '
                        f'{", ".join(BASELINES)} need no trained policy)') from None
    return load_policy(text, params, allow_change=allow_change)


def stacked_initial_conditions(params: Params, episodes: int, seed: int) -> InitialCondition:
    """Initial conditions of episodes k = 0..N-1 (seeds S + k), stacked: (N, U, 2), (N, I, 2),
    (N, I)."""
    ics = [initial_condition(params, seed + k) for k in range(episodes)]
    return InitialCondition(*(np.stack(a) for a in zip(*ics)))


def _median(values: np.ndarray) -> int | float:
    m = float(np.median(values))
    return int(m) if m.is_integer() else m


def evaluate(params: Params, policy: Any, episodes: int, seed: int,
             record: bool = False, returns: bool = False) -> dict[str, Any]:
    """Roll ``policy`` out for ``episodes`` episodes, episode k from seed ``seed`` + k.

    ``policy`` is a policy object (``reset(n_envs)``, ``act(obs, device_xy, t)``), a baseline name
    or a path (see :func:`resolve_policy`). Returns ``{'episodes': [...], 'summary': {...}}`` as in
    docs/interfaces.md; with ``record`` also ``'record'``: per-slot arrays, the episode axis first,
    ``uav_xy`` (N, T+1, U, 2) m, ``uav_battery`` (N, T+1, U) W*s, ``device_battery`` (N, T+1, I)
    mW*s, ``harvested`` (N, T, I) mW*s, ``hoe`` (N, T+1, I), ``wet`` (N, T, U) 0/1, ``reward`` and
    ``penalty`` (N, T, U), ``device_xy`` (N, I, 2) m (:func:`episode_record` slices one).
    With ``returns`` the summary also holds ``return_mean``, the mean r_ac = (1/U) sum_t sum_u
    r_u[t] of the paper's Fig. 2a (training's evaluations; not in the JSON of docs/interfaces.md).
    """
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise UserError(f'episodes must be an integer >= 1, got {episodes!r}')
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise UserError(f'seed must be an integer >= 0, got {seed!r}')
    episodes, seed = int(episodes), int(seed)
    policy = resolve_policy(policy, params, seed)
    s, e = params.scenario, params.energy
    env = VecEnv(params, n_envs=episodes, dtype=np.float64, auto_reset=False)
    obs = env.reset(init=stacked_initial_conditions(params, episodes, seed),
                    episode_seeds=np.arange(seed, seed + episodes))
    policy.reset(episodes)
    rec: dict[str, list[np.ndarray]] = {k: [] for k in RECORD_KEYS[:-1]}

    def keep_state() -> None:
        for k in ('uav_xy', 'uav_battery', 'device_battery', 'hoe'):
            rec[k].append(getattr(env.state, k).copy())

    if record:
        keep_state()
    info: dict[str, Any] = {}
    for _ in range(s.n_slots):
        action = np.asarray(policy.act(obs, env.state.device_xy, env.state.t),
                            dtype=np.float64)
        if not np.isfinite(action).all():
            raise UserError('the policy produced a non-finite action (NaN or infinite)')
        obs, reward, _, _, info = env.step(action)
        if record:
            keep_state()
            for k, v in (('harvested', info['harvested']), ('wet', info['wet']),
                         ('reward', reward), ('penalty', info['penalty'])):
                rec[k].append(np.asarray(v, dtype=np.float64).copy())

    satisfied = info['satisfied']
    battery = info['uav_battery']
    slots = info['slots_to_all_satisfied']
    rows = []
    for k in range(episodes):
        rows.append({
            'seed': seed + k,
            'h_total': float(info['h_total'][k]),
            'hoe_area': float(info['hoe_area'][k]),
            'satisfied': [bool(v) for v in satisfied[k]],
            'uav_battery_final': [float(v) for v in battery[k]],
            'collisions': int(info['collisions'][k]),
            'out_of_area': int(info['out_of_area'][k]),
            'slots_to_all_satisfied': int(slots[k]) if slots[k] >= 0 else None,
        })
    summary = {
        'episodes': episodes,
        'all_satisfied_rate': float(satisfied.all(axis=1).mean()),
        'h_total_mean': float(info['h_total'].mean()),
        'hoe_area_mean': float(info['hoe_area'].mean()),
        # Episodes that never satisfy every device count as T + 1 (docs/interfaces.md).
        'slots_to_all_satisfied_median': _median(np.where(slots >= 0, slots, s.n_slots + 1)),
        'uav_battery_final_min': float(battery.min()),
        'battery_constraint_rate': float((battery >= e.uav_battery_min).all(axis=1).mean()),
    }
    if returns:
        summary['return_mean'] = float(info['episode_return'].mean())
    out: dict[str, Any] = {'episodes': rows, 'summary': summary}
    if record:
        arrays = {k: np.stack(v, axis=1) for k, v in rec.items()}
        arrays['wet'] = arrays['wet'].astype(np.int8)
        arrays['device_xy'] = np.asarray(env.state.device_xy, dtype=np.float64).copy()
        out['record'] = arrays
    return out


def episode_record(record: dict[str, np.ndarray], k: int) -> dict[str, np.ndarray]:
    """Episode ``k`` of a batched ``record`` from :func:`evaluate`: the OUT.npz arrays of
    ``uav-wet replay`` (no episode axis) plus ``device_xy`` (I, 2)."""
    return {name: a[k] for name, a in record.items()}


def format_summary(summary: dict[str, Any], params: Params) -> str:
    """A few human-readable lines of a summary."""
    t = params.scenario.n_slots
    med = summary['slots_to_all_satisfied_median']
    med_txt = f'{med} of {t}' if med <= t else f'> {t} (most episodes never satisfy all)'
    return '\n'.join([
        f'episodes                     {summary["episodes"]}',
        f'all devices satisfied        {100 * summary["all_satisfied_rate"]:.1f} %',
        f'H_total mean (eq. 8)         {summary["h_total_mean"]:.2f}',
        f'HoE area mean (t = 1..T)     {summary["hoe_area_mean"]:.2f}',
        f'slots to all satisfied (med) {med_txt}',
        f'UAV energy left, min         {summary["uav_battery_final_min"]:.1f} W*s '
        f'(B_min {params.energy.uav_battery_min:g})',
        f'battery constraint met       {100 * summary["battery_constraint_rate"]:.1f} %',
    ])


