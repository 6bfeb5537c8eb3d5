"""The analysis figure: where the points went, how much margin was left, and Hdot_G."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib as mpl

mpl.use('Agg')
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon

from .core.events import KINDS, Event
from .io.table import ResultTable
from .quantities import POINTS, by_name

#: Points whose leaving the polygon shades the margins plot (the robot tips).
UNSTABLE_WHEN_OUTSIDE = ('zram', 'fri')


#: Trajectory samples further outside the polygon than this [m] are left out of the top view.
FAR_OUTSIDE_M = 0.25

#: Margins below this [mm] are drawn at it (an FRI far outside would flatten the plot).
MARGIN_FLOOR_MM = 300.0


#: A time series longer than this many buckets is drawn as its min/max envelope.
ENVELOPE_BUCKETS = 2000


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = ENVELOPE_BUCKETS
             ) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` reduced to each bucket's minimum and maximum, in their order.

    A long bag has far more samples than the figure has pixels: drawing each bucket's
    extremes keeps every spike and every gap (a bucket without a value stays a gap) at a
    fraction of matplotlib's time and memory.
    """
    n = len(t)
    size = -(-n // buckets)
    if size <= 2:
        return t, y
    m = -(-n // size)
    values = np.full(m * size, np.nan)
    values[:n] = y
    values = values.reshape(m, size)
    times = np.full(m * size, np.nan)
    times[:n] = t
    times = times.reshape(m, size)
    empty = np.isnan(values).all(axis=1)
    filled = np.where(np.isnan(values), np.inf, values)
    low = filled.argmin(axis=1)
    high = np.where(np.isnan(values), -np.inf, values).argmax(axis=1)
    first, second = np.minimum(low, high), np.maximum(low, high)
    rows = np.arange(m)
    out_t = np.column_stack([times[rows, first], times[rows, second]]).ravel()
    out_y = np.column_stack([values[rows, first], values[rows, second]]).ravel()
    out_y[np.repeat(empty, 2)] = np.nan
    return out_t, out_y


def _unstable_spans(t: np.ndarray, unstable: np.ndarray) -> list[tuple[float, float]]:
    spans = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], unstable.astype(int), [0]])))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        spans.append((float(t[start]), float(t[min(stop, len(t) - 1)])))
    return spans


def _external_and_friction(axis: plt.Axes, table: ResultTable, t: np.ndarray) -> None:
    """External force magnitude (a push is a spike) and each contact's friction margin."""
    force = np.linalg.norm(np.column_stack([table.column(f'ext_force_{a}') for a in 'xyz']),
                           axis=1)
    axis.plot(*envelope(t, force), color='#8c564b', linewidth=1.0, label='|external force| [N]')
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
    for contact in table.contacts:
        margin = table.column(f'friction_{contact}_margin')
        if np.isfinite(margin).any():
            friction.plot(*envelope(t, margin), next(styles, '-'), color='#17becf', linewidth=0.9,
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


def _timeline(axis: plt.Axes, table: ResultTable, t: np.ndarray, start_ns: int,
              events: Sequence[Event]) -> None:
    """One lane per contact (in contact: a bar) and per kind of event found (its spans)."""
    lanes: list[str] = []
    active = table.active
    for contact in table.contacts:
        inside = np.array([contact in a.split('+') for a in active], dtype=bool)
        for begin, end in _unstable_spans(t, inside):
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


def plot_analysis(table: ResultTable, path: Path, *, title: str = '',
                  events: Sequence[Event] = ()) -> None:
    """Draw the figure into ``path`` (PNG).

    Left: the support polygons seen from above with each point's trajectory. Right, top
    to bottom: a timeline of the contact phases and the stability events; signed margins
    over time (positive inside), spans where the ZRAM or FRI point is outside the polygon
    shaded; Hdot_G from the model and from the wrenches; the estimated external force and
    each contact's friction margin.
    """
    stamps = table.stamps_ns
    t = (stamps - stamps[0]) * 1e-9
    lanes = len(table.contacts) + len({(e.kind, e.contact) for e in events})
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
    _timeline(timeline, table, t, int(stamps[0]), events)

    for _, polygon in table.polygons:
        top.add_patch(Polygon(polygon, closed=True, fill=True, facecolor='#e8e8e8',
                              edgecolor='#9a9a9a', linewidth=0.6, alpha=0.35))
    for point in POINTS:
        prefix, label, colour = point.csv, point.label, point.colour
        x, y = table.column(f'{prefix}_x').copy(), table.column(f'{prefix}_y').copy()
        # Break the line where the point is far outside (a fall): no jumps across the view.
        far = ~(table.column(f'{prefix}_margin') >= -FAR_OUTSIDE_M)  # NaN: no polygon
        x[far] = np.nan
        y[far] = np.nan
        if np.isfinite(x).any():
            top.plot(x, y, color=colour, linewidth=1.0, label=label)
            finite = np.flatnonzero(np.isfinite(x))
            top.plot(x[finite[-1]], y[finite[-1]], 'o', color=colour, markersize=5)
    # Frame the view on the feet: points far outside (a fall) run off the edge.
    if table.polygons:
        corners = np.vstack([p for _, p in table.polygons])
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

    unstable = np.zeros(len(t), dtype=bool)
    floor = -MARGIN_FLOOR_MM
    for point in POINTS:
        margin = table.column(f'{point.csv}_margin')
        if np.isfinite(margin).any():
            margins.plot(*envelope(t, np.maximum(margin * 1000.0, floor)), color=point.colour,
                         linewidth=1.0, label=point.label)
        if point.name in UNSTABLE_WHEN_OUTSIDE:
            unstable |= np.nan_to_num(margin, nan=1.0) < 0.0
    for start, stop in _unstable_spans(t, unstable):
        margins.axvspan(start, stop, color='#d62728', alpha=0.12, linewidth=0)
    margins.axhline(0.0, color='k', linewidth=0.8)
    margins.set_ylim(floor * 1.05, None)
    margins.set_ylabel(f'signed margin [mm] (+ inside; clipped at {floor:.0f})')
    margins.set_title('Stability margins; shaded: ZRAM or FRI point outside the polygon')
    if margins.get_legend_handles_labels()[0]:
        margins.legend(loc='lower left', fontsize=8, ncol=3)
    margins.grid(alpha=0.3)

    for axis, style in (('x', '-'), ('y', '--')):
        rate.plot(*envelope(t, table.column(f'hgdot_{axis}')), style, color='#ff7f0e',
                  linewidth=1.0, label=f'model Hdot_G {axis}')
        rate.plot(*envelope(t, table.column(f'hgdot_meas_{axis}')), style, color='#1f77b4',
                  linewidth=1.0, alpha=0.8, label=f'measured Hdot_G {axis} (Eq. 5)')
    both = np.concatenate([table.column('hgdot_x'), table.column('hgdot_y'),
                           table.column('hgdot_meas_x'), table.column('hgdot_meas_y')])
    both = both[np.isfinite(both)]
    if len(both):
        low, high = np.percentile(both, [0.5, 99.5])
        pad = 0.25 * (high - low) + 1e-3
        rate.set_ylim(low - pad, high + pad)
    rate.set_ylabel('Hdot_G [N m]')
    rate.set_title('Rate of change of centroidal angular momentum (0.5-99.5 % range shown)')
    rate.legend(loc='best', fontsize=8, ncol=2)
    rate.grid(alpha=0.3)

    _external_and_friction(external, table, t)
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
