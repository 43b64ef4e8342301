"""One episode as an animated GIF (matplotlib FuncAnimation + PillowWriter, Agg backend), beside
the PNGs of :mod:`uav_wet.viz.plots`: devices coloured by HoE, UAV trails, charging discs and UAV
batteries; the artists are made once and updated in place per frame."""
from __future__ import annotations

from pathlib import Path

from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.artist import Artist
from matplotlib.lines import Line2D
import numpy as np
from PIL import Image

from uav_wet.errors import UserError
from uav_wet.fileio import atomic_write
from uav_wet.params import Params
from uav_wet.sim.physics import charging_radius
from uav_wet.viz.palette import device_colors, HOE_RED, SATISFIED
from uav_wet.viz.plots import _pyplot, EPISODE_KEYS, uav_label

ANIMATION_KEYS = (*EPISODE_KEYS, 'hoe')


class _GifWriter(PillowWriter):
    """PillowWriter writing a GIF whatever the file's name (the temporary file of
    :func:`uav_wet.fileio.atomic_write`), the frames quantized with Pillow's fast octree (a plot
    has a few hundred colours; Pillow's default median cut took most of the rendering time)."""

    def finish(self) -> None:
        frames = [f.quantize(256, method=Image.Quantize.FASTOCTREE) if f.mode == 'RGB' else f
                  for f in self._frames]
        frames[0].save(self.outfile, format='GIF', save_all=True, append_images=frames[1:],
                       duration=int(1000 / self.fps), loop=0)


class _Background(Artist):
    """An RGBA image of the canvas' size (rows top down) drawn at the figure's origin as it is:
    a figimage would resample it every frame."""
    zorder = -1

    def __init__(self, rgba: np.ndarray):
        super().__init__()
        self.rgba = rgba[::-1]

    def draw(self, renderer) -> None:
        gc = renderer.new_gc()
        renderer.draw_image(gc, 0, 0, self.rgba)
        gc.restore()


def _bake_static(fig, dynamic: list) -> None:
    """Render everything but the ``dynamic`` artists once into a figure image and hide it: a
    frame then draws that image and the few moving artists, not the axes, ticks and legend
    again (the figure's dpi must be the one it is saved with)."""
    keep = {id(a) for a in dynamic}
    shown = [a.get_visible() for a in dynamic]
    for a in dynamic:
        a.set_visible(False)
    fig.canvas.draw()
    background = np.asarray(fig.canvas.buffer_rgba()).copy()
    for a, on in zip(dynamic, shown):
        a.set_visible(on)
    for ax in fig.axes:
        for a in ax.get_children():
            if id(a) not in keep:
                a.set_visible(False)
    fig.add_artist(_Background(background))


def animate_episode(params: Params, record: dict[str, np.ndarray], path: str | Path,
                    fps: int = 10, dpi: int = 80) -> Path:
    """Write one episode as an animated GIF at ``path`` (atomically) and return the path.

    ``record`` as for :func:`uav_wet.viz.plots.plot_episode`, and ``hoe`` (T+1, I): one frame per
    state t = 0..T, titled "slot t/T, satisfied k/I"; the disc of the one-UAV charging radius
    lies under each UAV whose WET was on in the slot just flown (``wet[t-1]``); with
    ``uav_battery`` a side panel shows B_u[t] against B_u^min. ``fps`` frames per second.
    """
    missing = [k for k in ANIMATION_KEYS if k not in record]
    if missing:
        raise UserError(f'episode record lacks {", ".join(missing)}')
    if isinstance(fps, bool) or not isinstance(fps, (int, np.integer)) or fps < 1:
        raise UserError(f'fps must be an integer >= 1, got {fps!r}')
    s, e = params.scenario, params.energy
    uav_xy = np.asarray(record['uav_xy'], dtype=float)
    device_xy = np.asarray(record['device_xy'], dtype=float)
    device_battery = np.asarray(record['device_battery'], dtype=float)
    hoe = np.asarray(record['hoe'], dtype=float)
    wet = np.asarray(record['wet'])
    battery = np.asarray(record['uav_battery'], dtype=float) if 'uav_battery' in record else None
    n_t, n_u = uav_xy.shape[0] - 1, uav_xy.shape[1]
    n_i = device_xy.shape[0]
    w, l_ = s.area
    radius = charging_radius(params)

    plt = _pyplot()
    colors = plt.get_cmap('tab10')
    # Fixed positions in inches (not tight_layout: that leaves a layout engine, and with one
    # every savefig, i.e. every frame, draws the figure twice): the field's longer side 5 in.
    margin = 0.03 * max(w, l_)
    fw, fh = (5.0 * (d + 2 * margin) / (max(w, l_) + 2 * margin) for d in (w, l_))
    ncol = 2 if fw >= 4.9 else 1
    bottom, bw = (1.0 if ncol == 2 else 1.2), 0.45 * n_u + 0.4
    width = 0.75 + fw + (0.95 + bw + 0.15 if battery is not None else 0.3)
    height = bottom + fh + 0.45
    fig = plt.figure(figsize=(width, height), dpi=dpi)
    ax = fig.add_axes((0.75 / width, bottom / height, fw / width, fh / height))
    ax.add_patch(plt.Rectangle((0, 0), w, l_, fill=False, lw=1.0, ls='--', color='0.4'))
    ax.set(xlim=(-margin, w + margin), ylim=(-margin, l_ + margin), aspect='equal',
           xlabel='x [m]', ylabel='y [m]')
    devices = ax.scatter(device_xy[:, 0], device_xy[:, 1], s=110, marker='o', edgecolors='k',
                         linewidths=0.8, zorder=3,
                         c=device_colors(device_battery[0], hoe[0], e.device_threshold))
    for i in range(n_i):
        ax.annotate(f'D{i + 1}', device_xy[i], textcoords='offset points', xytext=(6, -12),
                    fontsize=8)
    discs, trails, heads, labels = [], [], [], []
    for u in range(n_u):
        c = colors(u % 10)
        discs.append(ax.add_patch(plt.Circle(tuple(uav_xy[0, u]), max(radius, 1e-9),
                                             fc=(*c[:3], 0.3), ec=c, lw=0.8, zorder=2,
                                             visible=False)))
        trails.append(ax.plot(uav_xy[:1, u, 0], uav_xy[:1, u, 1], '-', color=c, lw=1.2,
                              zorder=2.5)[0])
        heads.append(ax.plot(*uav_xy[0, u], marker='D', color=c, mec='k', ms=6, ls='none',
                             zorder=5)[0])
        labels.append(ax.annotate(uav_label(u), tuple(uav_xy[0, u]), textcoords='offset points',
                                  xytext=(7, 7), fontsize=8, color=c, zorder=6,
                                  annotation_clip=False))
    handles = [Line2D([], [], marker='o', ls='none', color=SATISFIED, mec='k',
                      label='device, $B_i \\geq B^{thr}$'),
               Line2D([], [], marker='o', ls='none', color=(1.0, 0.45, 0.0), mec='k',
                      label=f'device, below: yellow → red as HoE → {HOE_RED:g}'),
               plt.Circle((0, 0), 1, fc=(0.5, 0.5, 0.5, 0.3), ec='0.5', lw=0.8,
                          label=f'WET on: charging radius {radius:.1f} m')]
    if battery is not None:
        handles.append(Line2D([], [], color='r', ls='--', lw=1.2,
                              label=f'$B_u^{{min}}$ = {e.uav_battery_min / 1000:g} kW·s'))
    ax.legend(handles=handles, loc='upper center', bbox_to_anchor=(0.5, -0.55 / fh),
              ncol=ncol, fontsize=8, frameon=False, columnspacing=1.0, handletextpad=0.3)
    title = ax.set_title('', y=1.0, pad=8)  # y given: a fixed place (the axis is baked)

    bars, floor = [], []
    if battery is not None:
        bx = fig.add_axes(((1.7 + fw) / width, bottom / height, bw / width, fh / height))
        x = np.arange(n_u)
        bars = list(bx.bar(x, battery[0], color=[colors(u % 10) for u in range(n_u)]))
        floor = [bx.axhline(e.uav_battery_min, color='r', ls='--', lw=1.2, zorder=3)]
        bx.set_xticks(x, [uav_label(u).replace(' ', '\n') for u in range(n_u)], fontsize=7)
        bx.set(xlim=(-0.6, n_u - 0.4), ylim=(0, e.uav_battery_max * 1.08),
               ylabel='UAV battery $B_u[t]$ [kW·s]')
        bx.yaxis.set_major_formatter(lambda v, _: f'{v / 1000:g}')
        bx.set_title('batteries', fontsize=10, pad=8)

    def update(t: int) -> list:
        devices.set_facecolors(device_colors(device_battery[t], hoe[t], e.device_threshold))
        for u in range(n_u):
            x, y = uav_xy[t, u]
            trails[u].set_data(uav_xy[:t + 1, u, 0], uav_xy[:t + 1, u, 1])
            heads[u].set_data([x], [y])
            labels[u].xy = (x, y)
            left, up = x > 0.7 * w, y < 0.85 * l_
            labels[u].xyann = (-7 if left else 7, 7 if up else -15)
            labels[u].set_horizontalalignment('right' if left else 'left')
            discs[u].set_center((x, y))
            discs[u].set_visible(bool(t > 0 and radius > 0 and wet[t - 1, u] > 0))
        for u, bar in enumerate(bars):
            bar.set_height(battery[t, u])
        k = int((device_battery[t] >= e.device_threshold).sum())
        title.set_text(f'slot {t}/{n_t}, satisfied {k}/{n_i}')
        return [devices, title, *trails, *heads, *labels, *discs, *bars, *floor]

    _bake_static(fig, update(0))
    path = Path(path)

    def write(tmp: str) -> None:  # the animation made only once the folder is there
        anim = FuncAnimation(fig, update, frames=range(n_t + 1), blit=False, repeat=False)
        anim.save(tmp, writer=_GifWriter(fps=int(fps)), dpi=dpi)

    try:
        atomic_write(path, write, 0o644)
    except OSError as exc:
        raise UserError(f'cannot write {str(path)!r}: {exc.strerror or exc}') from None
    finally:
        plt.close(fig)
    return path


__all__ = ['animate_episode', 'device_colors']
