"""PNG plots (matplotlib, Agg backend): one episode as in the paper's Figs. 3-5.

Every plotting function takes plain arrays and an output folder and returns the paths it wrote,
so that new figure families (e.g. training curves) sit beside :func:`plot_episode` as functions
of their own.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from uav_wet.errors import UserError
from uav_wet.params import Params

EPISODE_KEYS = ('uav_xy', 'device_xy', 'device_battery', 'wet')


def uav_label(u: int, namespace: str = '') -> str:
    """UAV index ``u`` (0-based, as the ROS namespaces ``/uav<u>``) as every display names it
    (the figures, the live page, ``uav-wet bag info``): the paper's UAV-(u+1), with its
    namespace, under the world's ``namespace`` if it has one (``/sim0``: ``UAV-1
    (/sim0/uav0)``)."""
    ns = namespace.strip('/')
    return f'UAV-{u + 1} ({"/" + ns if ns else ""}/uav{u})'


def _pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (imported lazily: slow import)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _out_dir(out_dir: str | Path) -> Path:
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f'cannot create plot folder {str(out)!r}: {exc.strerror}') from None
    return out


def _save(fig: Any, path: Path) -> Path:
    try:
        fig.savefig(path, dpi=120)
    except OSError as exc:
        raise UserError(f'cannot write {str(path)!r}: {exc.strerror}') from None
    finally:
        _pyplot().close(fig)
    return path


def plot_episode(params: Params, record: dict[str, np.ndarray],
                 out_dir: str | Path) -> list[Path]:
    """Plots of one episode; returns the written PNG paths.

    ``record`` holds the OUT.npz arrays of ``uav-wet replay`` (or one episode of
    ``evaluate(..., record=True)``, see :func:`uav_wet.act.evaluate.episode_record`) plus the
    device positions: ``uav_xy`` (T+1, U, 2) m, ``device_xy`` (I, 2) m, ``device_battery`` (T+1, I)
    mW*s, ``wet`` (T, U) 0/1 and, optionally, ``uav_battery`` (T+1, U) W*s.

    Writes ``trajectories.png`` (paper Fig. 3: UAV paths over the device map with start and end
    markers, the one-UAV charging radius and the area bounds), ``device_battery.png`` (Fig. 4:
    B_i[t] with the B^thr line), ``wet_decisions.png`` (Fig. 5: C_u[t] per UAV) and, when
    ``uav_battery`` is given, ``uav_battery.png`` (B_u[t] with the B_u^min line).
    """
    from uav_wet.sim.physics import charging_radius

    missing = [k for k in EPISODE_KEYS if k not in record]
    if missing:
        raise UserError(f'episode record lacks {", ".join(missing)}')
    plt = _pyplot()
    out = _out_dir(out_dir)
    s, e = params.scenario, params.energy
    uav_xy = np.asarray(record['uav_xy'])
    device_xy = np.asarray(record['device_xy'])
    device_battery = np.asarray(record['device_battery'])
    wet = np.asarray(record['wet'])
    n_u, n_i = uav_xy.shape[1], device_xy.shape[0]
    colors = plt.get_cmap('tab10')
    slots = np.arange(uav_xy.shape[0])
    paths = []

    # Fig. 3: trajectories over the device map.
    fig, ax = plt.subplots(figsize=(8.0, 6.0))
    w, l_ = s.area
    ax.add_patch(plt.Rectangle((0, 0), w, l_, fill=False, lw=1.0, ls='--', color='0.4'))
    radius = charging_radius(params)
    for i in range(n_i):
        x, y = device_xy[i]
        ax.add_patch(plt.Circle((x, y), radius, color='0.6', alpha=0.25, lw=0))
        ax.plot(x, y, marker='^', color='k', ms=8, ls='none', label='IoT device' if i == 0
                else None)
        ax.annotate(f'D{i + 1}', (x, y), textcoords='offset points', xytext=(5, 5))
    for u in range(n_u):
        c = colors(u % 10)
        ax.plot(uav_xy[:, u, 0], uav_xy[:, u, 1], '-', color=c, lw=1.2, label=uav_label(u))
        ax.plot(*uav_xy[0, u], marker='o', color=c, ms=7, ls='none')
        ax.plot(*uav_xy[-1, u], marker='s', color=c, ms=7, ls='none', mfc='none', mew=1.5)
    ax.plot([], [], 'o', color='0.3', label='start')
    ax.plot([], [], 's', color='0.3', mfc='none', label='end')
    ax.add_patch(plt.Circle((np.nan, np.nan), 1, color='0.6', alpha=0.25, lw=0,
                            label=f'charging radius {radius:.1f} m'))
    margin = 0.03 * max(w, l_)
    ax.set_xlim(-margin, w + margin)
    ax.set_ylim(-margin, l_ + margin)
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title("UAVs' trajectories")
    ax.legend(loc='upper left', bbox_to_anchor=(1.02, 1.0), fontsize=8)
    fig.tight_layout()
    paths.append(_save(fig, out / 'trajectories.png'))

    # Fig. 4: device batteries over time with the threshold.
    fig, ax = plt.subplots(figsize=(8.0 if n_i <= 8 else 9.0, 4.0))
    dev_colors = plt.get_cmap('tab10' if n_i <= 10 else 'tab20')
    for i in range(n_i):
        ax.plot(slots, device_battery[:, i], color=dev_colors(i % 20), label=f'D{i + 1}')
    ax.axhline(e.device_threshold, color='r', ls='--', lw=1.0,
               label=f'$B^{{thr}}$ = {e.device_threshold:g} mW·s')
    ax.set_xlabel('slot t')
    ax.set_ylabel('device battery $B_i[t]$ [mW·s]')
    ax.set_title("IoT devices' battery energy")
    ax.set_xlim(0, slots[-1])
    ax.legend(loc='upper left', bbox_to_anchor=(1.02, 1.0), fontsize=8,
              ncol=1 if n_i <= 8 else 2)
    fig.tight_layout()
    paths.append(_save(fig, out / 'device_battery.png'))

    # Fig. 5: each UAV's WET decisions C_u[t].
    fig, axes = plt.subplots(n_u, 1, figsize=(6.4, 1.2 + 1.1 * n_u), sharex=True,
                             squeeze=False)
    for u in range(n_u):
        ax = axes[u, 0]
        ax.step(np.arange(wet.shape[0]), wet[:, u], where='post', color=colors(u % 10))
        ax.set_ylim(-0.15, 1.15)
        ax.set_yticks([0, 1])
        ax.set_ylabel(uav_label(u))
    axes[0, 0].set_title('WET decisions $C_u[t]$ (1 = on)')
    axes[-1, 0].set_xlabel('slot t')
    axes[-1, 0].set_xlim(0, max(wet.shape[0] - 1, 1))
    fig.tight_layout()
    paths.append(_save(fig, out / 'wet_decisions.png'))

    if 'uav_battery' in record:
        uav_battery = np.asarray(record['uav_battery'])
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        for u in range(n_u):
            ax.plot(slots, uav_battery[:, u], color=colors(u % 10), label=uav_label(u))
        ax.axhline(e.uav_battery_min, color='r', ls='--', lw=1.0,
                   label=f'$B_u^{{min}}$ = {e.uav_battery_min:g} W·s')
        ax.set_xlabel('slot t')
        ax.set_ylabel('UAV battery $B_u[t]$ [W·s]')
        ax.set_title("UAVs' battery energy")
        ax.set_xlim(0, slots[-1])
        ax.set_ylim(0, e.uav_battery_max * 1.02)
        ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(_save(fig, out / 'uav_battery.png'))
    return paths


__all__ = ['plot_episode']


# -- training curves (paper Fig. 2) ---------------------------------------------------------------
def read_run(folder: str | Path) -> tuple[str, dict[str, np.ndarray]]:
    """A training run folder of ``uav-wet train`` (or of the ROS 2 controller in training mode):
    its method (``config.json``; ``LABEL=FOLDER`` names the group instead) and the columns of
    ``progress.csv`` that Fig. 2 needs (rows without a finished episode dropped), plus the
    periodic evaluations (``eval_episodes``, ``eval_all_satisfied_rate``)."""
    import csv
    import json

    label, sep, rest = str(folder).partition('=')
    if sep and not Path(folder).exists():
        folder = rest
    else:
        label = ''
    folder = Path(folder)
    try:
        config = json.loads((folder / 'config.json').read_text())
        with (folder / 'progress.csv').open(newline='') as f:
            rows = [r for r in csv.DictReader(f) if r.get('return')]
    except (OSError, ValueError) as exc:
        raise UserError(f'{str(folder)!r} is not a readable training run folder (config.json and '
                        f'progress.csv of `uav-wet train`): {exc}') from None
    if not rows:
        raise UserError(f'training run {str(folder)!r} has no finished episode yet')
    def column(records: list[dict[str, str]], key: str) -> np.ndarray:
        return np.array([float(r[key]) if r.get(key) else np.nan for r in records])

    cols = {k: column(rows, k) for k in ('episodes', 'return', 'h_total', 'time_s')}
    evals = [r for r in rows if r.get('eval_all_satisfied_rate')]
    # Evaluations of the imitation rounds (imitation.csv) come first on the time axis.
    imitation = []
    if (folder / 'imitation.csv').exists():
        with (folder / 'imitation.csv').open(newline='') as f:
            imitation = [r for r in csv.DictReader(f) if r.get('eval_all_satisfied_rate')]
    cols['eval_episodes'] = column(evals, 'episodes')
    cols['eval_time_s'] = column(imitation + evals, 'time_s')
    for k in ('all_satisfied_rate', 'hoe_area_mean'):
        cols[f'eval_{k}'] = column(evals, f'eval_{k}')
        cols[f'eval_{k}_timed'] = column(imitation + evals, f'eval_{k}')
    return label or str(config.get('args', {}).get('method', folder.name)), cols


def _display(name: str) -> str:
    """Method names as the paper writes them (MAGRL-HOE-G); other labels as given."""
    return name.upper() if name.startswith('magrl') else name


def _mean_ci(curves: list[tuple[np.ndarray, np.ndarray]], grid: np.ndarray,
             window: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean and 95 % confidence half-width (normal approximation, 1.96 s / sqrt(n)) over runs of
    the moving-average-smoothed curves, interpolated onto ``grid``."""
    from uav_wet.experiments.stats import ci95

    ys = []
    for x, y in curves:
        k = max(1, min(window, len(y)))
        smooth = np.convolve(y, np.ones(k) / k, mode='valid')
        ys.append(np.interp(grid, x[k - 1:], smooth))
    ys = np.array(ys)
    half = ci95(ys, axis=0)
    return ys.mean(axis=0), half


def plot_training_curves(runs: list[str | Path], out_dir: str | Path, window: int = 20,
                         x: str = 'episodes') -> list[Path]:
    """The paper's Fig. 2 from training runs: accumulated reward r_ac and H_total against
    training episodes, one line per method (mean over its runs, i.e. seeds) with a shaded 95 %
    confidence band; and the periodic deterministic evaluation (all-satisfied rate, HoE area).
    Writes ``training_reward.png``, ``training_h_total.png``, ``training_eval.png`` and
    ``training_eval_hoe.png``. With ``x='time'`` the axis is training time in minutes (the
    evaluations then include the imitation rounds of ``imitation.csv``)."""
    if x not in ('episodes', 'time'):
        raise UserError(f'x axis {x!r} is not allowed; allowed: episodes, time')
    by_method: dict[str, list[dict[str, np.ndarray]]] = {}
    for folder in runs:
        method, cols = read_run(folder)
        by_method.setdefault(method, []).append(cols)
    plt = _pyplot()
    out = _out_dir(out_dir)
    paths = []
    xlabel = 'training episode' if x == 'episodes' else 'training time [min]'

    def panel(key: str, xkey: str, name: str, label: str, title: str, smooth: int) -> None:
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        for method, cols in sorted(by_method.items()):
            scale = 1.0 if x == 'episodes' else 1.0 / 60.0
            end = min(c[xkey][-1] for c in cols) * scale
            grid = np.linspace(max(c[xkey][0] for c in cols) * scale, end, 200)
            mean, half = _mean_ci([(c[xkey] * scale, c[key]) for c in cols], grid, smooth)
            line, = ax.plot(grid, mean, label=f'{_display(method)} ({len(cols)} runs)')
            ax.fill_between(grid, mean - half, mean + half, color=line.get_color(), alpha=0.2)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(label)
        ax.set_title(title)
        ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(_save(fig, out / name))

    row_x = 'episodes' if x == 'episodes' else 'time_s'
    if any(np.isnan(c[row_x]).any() for cols in by_method.values() for c in cols):
        raise UserError(f'--x {x}: some run has no {row_x} column in its progress.csv')
    for key, name, label in (('return', 'training_reward.png', r'accumulated reward $r_{ac}$'),
                             ('h_total', 'training_h_total.png', r'$H_{total}$')):
        panel(key, row_x, name, label, f'{label} during training (mean, 95 % CI over runs)',
              window)
    ev_x, suffix = ('eval_episodes', '') if x == 'episodes' else ('eval_time_s', '_timed')
    if all(c[ev_x].size > 1 for cols in by_method.values() for c in cols):
        for key, name, label in (
                ('eval_all_satisfied_rate', 'training_eval.png',
                 'all-satisfied rate, deterministic evaluation'),
                ('eval_hoe_area_mean', 'training_eval_hoe.png',
                 'HoE area (t = 1..T), deterministic evaluation')):
            if all(np.isfinite(c[key + suffix]).all() for cols in by_method.values()
                   for c in cols):
                panel(key + suffix, ev_x, name, label,
                      'periodic evaluation during training (mean, 95 % CI over runs)', 1)
    return paths
