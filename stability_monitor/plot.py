"""The analysis figure: where the points went, how much margin was left, and Hdot_G.

Drawn from a :class:`~stability_monitor.figure.FigureData`, gathered during the analysis.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib as mpl

mpl.use('Agg')
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import PolyCollection

from .core.events import KINDS, Event
from .figure import FAR_OUTSIDE_M, MARGIN_FLOOR_MM, FigureData
from .quantities import POINTS, by_name

__all__ = ['plot_analysis']


def _external_and_friction(axis: plt.Axes, data: FigureData) -> None:
    """External force magnitude (a push is a spike) and each contact's friction margin."""
    axis.plot(*data.series['force'].points(), color='#8c564b', linewidth=1.0,
              label='|external force| [N]')
    force = data.sample('force')
    finite = force[np.isfinite(force)]
    if len(finite):  # an impact (a fall) would flatten the rest
        axis.set_ylim(0.0, max(1.25 * float(np.percentile(finite, 99.0)), 10.0))
    axis.set_ylabel('external force [N] (0-99 % range shown)')
    axis.set_xlabel('time [s]')
    axis.set_title('External force (pushes: m (a_G - g) - the measured contact forces) '
                   'and friction margins')
    axis.grid(alpha=0.3)
    friction = axis.twinx()
    styles = iter(('-', '--', ':', '-.'))
    for contact in data.contacts:
        margin = data.series[f'friction_{contact}']
        if margin.finite():
            friction.plot(*margin.points(), next(styles, '-'), color='#17becf', linewidth=0.9,
                          label=f'{contact} friction margin')
    friction.axhline(0.0, color='#17becf', linewidth=0.6)
    friction.set_ylim(-0.5, None)
    friction.set_ylabel('friction margin mu - |f_t| / f_n')
    lines = axis.get_legend_handles_labels()[0] + friction.get_legend_handles_labels()[0]
    labels = axis.get_legend_handles_labels()[1] + friction.get_legend_handles_labels()[1]
    axis.legend(lines, labels, loc='upper left', fontsize=8)


#: Colour of each event kind on the timeline (the points' own colours for theirs).
EVENT_COLOURS = {'fall': '#000000', 'zmp_cop_disagree': by_name('zmp').colour,
                 'push': by_name('external_wrench').colour, 'slip': '#17becf',
                 'flight': '#bcbd22',
                 **{f'{p}_outside': by_name(p).colour for p in ('fri', 'capture_point', 'zram')}}


def _timeline(axis: plt.Axes, data: FigureData, start_ns: int,
              events: Sequence[Event]) -> None:
    """One lane per contact (in contact: a bar) and per kind of event found (its spans)."""
    lanes: list[str] = []
    for contact in data.contacts:
        for begin, end in data.in_contact[contact].spans():
            axis.broken_barh([(begin, max(end - begin, 1e-3))], (len(lanes) - 0.35, 0.7),
                             color='#9a9a9a')
        lanes.append(f'{contact} in contact')
    for kind in KINDS:
        spans = [e for e in events if e.kind == kind]
        for contact in sorted({e.contact for e in spans}):
            lane = len(lanes)
            bars = [((e.start_ns - start_ns) * 1e-9, max(e.duration, 1e-3))
                    for e in spans if e.contact == contact]
            axis.broken_barh(bars, (lane - 0.35, 0.7), color=EVENT_COLOURS[kind])
            lanes.append(f'{kind}{f" ({contact})" if contact else ""} ({len(bars)})')
    axis.set_yticks(range(len(lanes)), lanes, fontsize=8)
    axis.set_ylim(len(lanes) - 0.5, -0.5)
    axis.set_title('Contact phases and stability events (events.csv)' if events else
                   'Contact phases; no stability event')
    axis.grid(alpha=0.3, axis='x')


def plot_analysis(data: FigureData, path: Path, *, title: str = '',
                  events: Sequence[Event] = ()) -> None:
    """Draw the figure into ``path`` (PNG).

    Left: the support polygons seen from above with each point's trajectory. Right, top
    to bottom: a timeline of the contact phases and the stability events; signed margins
    over time (positive inside), spans where the ZRAM or FRI point is outside the polygon
    shaded; Hdot_G from the model and from the wrenches; the estimated external force and
    each contact's friction margin.
    """
    if data.first_ns is None:
        raise ValueError('no row to draw')
    # Titles at the axes' top: placed automatically, matplotlib measures every axes'
    # decorations at each draw (a sixth of it), and none lies above an axes here.
    with plt.rc_context({'axes.titley': 1.0}):
        _draw(data, path, title, events)


def _draw(data: FigureData, path: Path, title: str, events: Sequence[Event]) -> None:
    lanes = len(data.contacts) + len({(e.kind, e.contact) for e in events})
    height = 12 + 0.15 * lanes
    # Fixed margins [inches]: matplotlib's constrained layout took a third of the drawing.
    fig = plt.figure(figsize=(15, height))
    grid = fig.add_gridspec(4, 2, width_ratios=[1.0, 1.35], left=0.06, right=0.94,
                            bottom=0.5 / height, top=1.0 - 0.7 / height, wspace=0.28,
                            hspace=0.32,
                            height_ratios=[0.25 + 0.12 * lanes, 1.0, 1.0, 1.0])
    top = fig.add_subplot(grid[:, 0])
    timeline = fig.add_subplot(grid[0, 1])
    margins = fig.add_subplot(grid[1, 1], sharex=timeline)
    rate = fig.add_subplot(grid[2, 1], sharex=timeline)
    external = fig.add_subplot(grid[3, 1], sharex=timeline)
    _timeline(timeline, data, data.first_ns, events)

    # One collection, not a patch each: 256 patches took a seventh of the drawing.
    top.add_collection(PolyCollection([polygon for _, polygon in data.polygons], closed=True,
                                      facecolor='#e8e8e8', edgecolor='#9a9a9a',
                                      linewidth=0.6, alpha=0.35))
    for point in POINTS:
        label, colour = point.label, point.colour
        # The line breaks where the point is far outside (a fall): no jumps across the view.
        last = data.last_point.get(point.name)
        if last is not None:
            path_xy = data.path(point.name)
            top.plot(path_xy[:, 0], path_xy[:, 1], color=colour, linewidth=1.0, label=label)
            top.plot(*last, 'o', color=colour, markersize=5)
    # Frame the view on the feet: points far outside (a fall) run off the edge.
    if data.polygons:
        corners = np.vstack([p for _, p in data.polygons])
        low, high = corners.min(axis=0) - 0.35, corners.max(axis=0) + 0.35
        top.set_xlim(low[0], high[0])
        top.set_ylim(low[1], high[1])
    top.set_aspect('equal', adjustable='box')
    top.set_xlabel('x [m] (world)')
    top.set_ylabel('y [m] (world)')
    top.set_title('Top view: support polygons (grey) and point trajectories\n'
                  f'(dot: last; not drawn more than {FAR_OUTSIDE_M * 100:.0f} cm outside)')
    if top.get_legend_handles_labels()[0]:
        top.legend(loc='best', fontsize=8)
    else:
        top.text(0.5, 0.5, 'no sample could be analysed', transform=top.transAxes,
                 ha='center', va='center', color='#d62728')
    top.grid(alpha=0.3)

    floor = -MARGIN_FLOOR_MM
    for point in POINTS:
        margin = data.series[f'margin_{point.name}']
        if margin.finite():
            margins.plot(*margin.points(), color=point.colour, linewidth=1.0, label=point.label)
    for start, stop in data.unstable.spans():
        margins.axvspan(start, stop, color='#d62728', alpha=0.12, linewidth=0)
    margins.axhline(0.0, color='k', linewidth=0.8)
    margins.set_ylim(floor * 1.05, None)
    margins.set_ylabel(f'signed margin [mm] (+ inside; clipped at {floor:.0f})')
    margins.set_title('Stability margins; shaded: ZRAM or FRI point outside the polygon')
    if margins.get_legend_handles_labels()[0]:
        margins.legend(loc='lower left', fontsize=8, ncol=3)
    margins.grid(alpha=0.3)

    for axis, style in (('x', '-'), ('y', '--')):
        rate.plot(*data.series[f'hgdot_{axis}'].points(), style, color='#ff7f0e',
                  linewidth=1.0, label=f'model Hdot_G {axis}')
        rate.plot(*data.series[f'hgdot_meas_{axis}'].points(), style, color='#1f77b4',
                  linewidth=1.0, alpha=0.8, label=f'measured Hdot_G {axis} (Eq. 5)')
    both = data.sample('hgdot')
    both = both[np.isfinite(both)]
    if len(both):
        low, high = np.percentile(both, [0.5, 99.5])
        pad = 0.25 * (high - low) + 1e-3
        rate.set_ylim(low - pad, high + pad)
    rate.set_ylabel('Hdot_G [N m]')
    rate.set_title('Rate of change of centroidal angular momentum (0.5-99.5 % range shown)')
    rate.legend(loc='best', fontsize=8, ncol=2)
    rate.grid(alpha=0.3)

    _external_and_friction(external, data)
    if title:
        fig.suptitle(title)
    # zlib level 3: half the time of the default 6 for a file 5 % larger.
    fig.savefig(path, dpi=110, pil_kwargs={'compress_level': 3})
    plt.close(fig)
