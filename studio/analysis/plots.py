"""PNG figures of a board evaluation: Allan deviation, noise spectra, time series, sample periods, clock offset.

matplotlib is imported only when a figure is drawn (the core studio never needs it). Figures are built
on `matplotlib.figure.Figure` with the Agg canvas directly, not through pyplot, so no global figure
state is touched and it renders headless. Each function returns PNG bytes.
"""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np

from studio.analysis.noise import AXES, SENSOR_UNITS
from studio.analysis.session import BoardEvaluation, SessionArrays
from studio.analysis.timing import clock_drift_ppm

AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f77b4")
DENSITY_LABEL = {"accel": ("µg/√Hz", 1e6), "gyro": ("mdps/√Hz", 1e3), "mag": ("nT/√Hz", 1e3),
                 "pressure": ("Pa/√Hz", 1.0)}
UNIT_LABEL = {"g": "g", "dps": "°/s", "ut": "µT", "pa": "Pa"}


class PlotsUnavailable(RuntimeError):
    """matplotlib is not installed; the message says how to get it."""


def _figure(rows: int, cols: int, width_in: float = 11.0, row_in: float = 3.2) -> Any:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # the plot path is optional; say how to enable it
        raise PlotsUnavailable("plots need matplotlib (pip install matplotlib)") from exc
    fig = Figure(figsize=(width_in, row_in * rows), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=96)
    return buf.getvalue()


def _draw_allan(ax: Any, ev: BoardEvaluation, sensor: str) -> None:
    noise = ev.sensors[sensor]
    unit = UNIT_LABEL[SENSOR_UNITS[sensor]]
    names = AXES if len(noise.axes) == 3 else ("",)
    if not any(len(a.taus_s) and np.isfinite(a.adev).any() for a in noise.axes):
        _say(ax, f"too few {sensor} readings for an Allan deviation")
    for name, colour, a in zip(names, AXIS_COLOURS, noise.axes):
        if len(a.taus_s) == 0:
            continue
        ax.loglog(a.taus_s, a.adev, color=colour, label=name or sensor)
        _draw_allan_band(ax, a, colour)
        f = a.allan
        if f.random_walk is not None:
            ax.loglog(a.taus_s, f.random_walk / np.sqrt(a.taus_s), color=colour, ls=":", lw=0.8)
            ax.plot([1.0], [f.random_walk], marker="o", color=colour, ms=4)
        if f.bias_instability is not None and f.bias_instability_tau_s is not None:
            ax.plot([f.bias_instability_tau_s], [f.bias_instability * 0.664], marker="v", color=colour, ms=5)
    ax.set_title(f"{sensor}: Allan deviation, 68 % band (dotted: −1/2 fit, ● N at τ = 1 s, ▼ minimum)",
                 fontsize=9)
    ax.set_xlabel("τ (s)")
    ax.set_ylabel(f"σ(τ) ({unit})")
    ax.grid(True, alpha=0.3)
    _legend(ax)


def _draw_allan_band(ax: Any, a: Any, colour: str) -> None:
    """The ADEV's confidence band; τ without bounds (no noise type identified) leave a gap, not a guess."""
    lo, hi = np.asarray(a.adev_lo, dtype=float), np.asarray(a.adev_hi, dtype=float)
    ok = np.isfinite(lo) & np.isfinite(hi) & (lo > 0)
    if ok.any():
        ax.fill_between(a.taus_s, np.where(ok, lo, np.nan), np.where(ok, hi, np.nan), where=ok,
                        color=colour, alpha=0.2, lw=0)


def _say(ax: Any, sentence: str) -> None:
    """A sentence in the middle of a panel that has nothing to draw, so the sheet says why it is empty."""
    ax.text(0.5, 0.5, sentence, ha="center", va="center", transform=ax.transAxes)


def _legend(ax: Any) -> None:
    """A legend when the panel drew labelled lines (matplotlib warns on an empty one)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)


def _log_binned(f: np.ndarray, p: np.ndarray, bins: int = 80, min_count: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """The PSD averaged in log-spaced frequency bins: the plot then shows the level, not the χ² scatter.

    Adjacent bins are merged, from the lowest frequency up, until each averages at least `min_count`
    frequencies (the lowest bins of a log scale hold one frequency each, and would stay as jagged as the
    raw estimate); the last group keeps what is left. Only positive, finite frequencies with finite values
    are binned (none: two empty arrays).
    """
    keep = np.isfinite(f) & (f > 0) & np.isfinite(p)
    f, p = f[keep], p[keep]
    if not len(f):
        return f, p
    edges = np.logspace(np.log10(f.min()), np.log10(f.max()), bins + 1)
    # 10**log10(f) can round to either side of f: the lowest and highest frequency belong to the end bins
    which = np.clip(np.searchsorted(edges, f, side="right") - 1, 0, bins - 1)
    counts = np.bincount(which, minlength=bins)[:bins]
    sums = np.bincount(which, weights=p, minlength=bins)[:bins]
    fsum = np.bincount(which, weights=f, minlength=bins)[:bins]
    groups = np.zeros(bins, dtype=int)
    group, filled = 0, 0
    for i, n in enumerate(counts):
        groups[i] = group
        filled += int(n)
        if filled >= min_count:
            group, filled = group + 1, 0
    if filled and group:  # a short remainder joins the group before it rather than plot a jagged end
        groups[groups == group] = group - 1
    n = np.bincount(groups, weights=counts)
    ok = n > 0
    return np.bincount(groups, weights=fsum)[ok] / n[ok], np.bincount(groups, weights=sums)[ok] / n[ok]


def _draw_psd(ax: Any, ev: BoardEvaluation, sensor: str) -> None:
    noise = ev.sensors[sensor]
    label, scale = DENSITY_LABEL[sensor]
    names = AXES if len(noise.axes) == 3 else ("",)
    drawn = 0
    for name, colour, a in zip(names, AXIS_COLOURS, noise.axes):
        f, p = a.psd_freqs_hz, a.psd
        if len(f) < 2:
            continue
        fb, pb = _log_binned(f[1:], p[1:])
        if not len(fb):
            continue
        ax.loglog(fb, np.sqrt(pb) * scale, color=colour, lw=0.9, label=name or sensor)
        drawn += 1
        if math.isfinite(a.noise_density):
            ax.axhline(a.noise_density * scale, color=colour, ls="--", lw=0.8)
    if not drawn:
        _say(ax, f"too few {sensor} readings for a spectrum")
    for c in ev.checks:
        if c.key.startswith(f"{sensor}.noise_density"):
            ax.axhline(c.limit, color="k", lw=1.2, label=f"datasheet {c.limit:g}")
    if drawn:
        _at_least_a_decade(ax)
    ax.set_title(f"{sensor}: noise density √PSD, Welch-averaged (dashed: white-band level)", fontsize=9)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(label)
    ax.grid(True, alpha=0.3)
    _legend(ax)


def _at_least_a_decade(ax: Any) -> None:
    """Widens a log y-axis to a decade about its middle: autoscaled to a flat white spectrum, a ±10 %
    estimator scatter would fill the panel and read as structure."""
    lo, hi = ax.get_ylim()
    if lo > 0 and hi > 0 and hi / lo < 10.0:
        middle = math.sqrt(lo * hi)
        ax.set_ylim(middle / math.sqrt(10.0), middle * math.sqrt(10.0))


def _draw_series(ax: Any, arrays: SessionArrays, sensor: str) -> None:
    rows = arrays.sensor_rows(sensor)
    t = arrays.t_s[rows]
    v = arrays.sensor_values(sensor)[rows]
    if not len(v):
        _say(ax, f"no {sensor} readings")
    if not np.isfinite(t).any():
        t = np.arange(len(v), dtype=float)
    step = max(1, len(t) // 4000)  # a still recording plotted at ~4000 points looks the same and renders fast
    v2 = v.reshape(len(v), -1)
    names = AXES if v2.shape[1] == 3 else ("",)
    for i, (name, colour) in enumerate(zip(names, AXIS_COLOURS)):
        col = v2[::step, i]
        if not np.isfinite(col).any():
            continue
        ax.plot(t[::step], col - np.nanmean(col), color=colour, lw=0.5, label=name or sensor)
    ax.set_title(f"{sensor}: readings minus their mean", fontsize=9)
    ax.set_xlabel("board time (s)")
    ax.set_ylabel(UNIT_LABEL[SENSOR_UNITS[sensor]])
    ax.grid(True, alpha=0.3)
    _legend(ax)


def _draw_histogram(ax: Any, ev: BoardEvaluation) -> None:
    h = ev.timing.histogram
    if any(h.counts):
        edges = np.asarray(h.edges_s) * 1e3
        ax.bar(edges[:-1], h.counts, width=np.diff(edges), align="edge", color="#555")
        ax.set_yscale("log")
        ax.set_ylim(bottom=0.7)
    else:
        _say(ax, "no sample periods to count (no board timestamps, or too few)")
    outside = f"; {h.below} shorter, {h.above} longer than shown" if h.below or h.above else ""
    ax.set_title(f"sample periods ({ev.timing.gaps} gaps{outside})", fontsize=9)
    ax.set_xlabel("period (ms)")
    ax.set_ylabel("count")
    ax.grid(True, alpha=0.3)


def _draw_clock(ax: Any, arrays: SessionArrays) -> None:
    ok = np.isfinite(arrays.t_s) & np.isfinite(arrays.host_t_s)
    ax.set_title("host − board time (the lower envelope follows the clock drift)", fontsize=9)
    ax.set_xlabel("board time (s)")
    ax.set_ylabel("offset (ms)")
    if ok.sum() < 3:
        ax.text(0.5, 0.5, "no host timestamps in this source", ha="center", va="center", transform=ax.transAxes)
        return
    t, off = arrays.t_s[ok], arrays.host_t_s[ok] - arrays.t_s[ok]
    off = (off - off.min()) * 1e3
    step = max(1, len(t) // 8000)
    ax.plot(t[::step], off[::step], ".", ms=1, color="#555")
    drift, _ = clock_drift_ppm(t, arrays.host_t_s[ok])
    if drift is not None:
        ax.set_title(f"host − board time (drift {drift:+.1f} ppm)", fontsize=9)
    ax.grid(True, alpha=0.3)


def allan_png(ev: BoardEvaluation) -> bytes:
    """One panel per sensor: Allan deviation per axis with the fitted −1/2 line and the minimum."""
    sensors = list(ev.sensors)
    fig = _figure(max(1, len(sensors)), 1)
    for i, s in enumerate(sensors):
        _draw_allan(fig.add_subplot(len(sensors), 1, i + 1), ev, s)
    return _png(fig)


def psd_png(ev: BoardEvaluation) -> bytes:
    """One panel per sensor: √PSD per axis with the white-band level and any datasheet limit."""
    sensors = list(ev.sensors)
    fig = _figure(max(1, len(sensors)), 1)
    for i, s in enumerate(sensors):
        _draw_psd(fig.add_subplot(len(sensors), 1, i + 1), ev, s)
    return _png(fig)


def series_png(ev: BoardEvaluation, arrays: SessionArrays) -> bytes:
    """One panel per sensor: the readings over the session, minus their mean."""
    sensors = list(ev.sensors)
    fig = _figure(max(1, len(sensors)), 1, row_in=2.4)
    for i, s in enumerate(sensors):
        _draw_series(fig.add_subplot(len(sensors), 1, i + 1), arrays, s)
    return _png(fig)


def timing_png(ev: BoardEvaluation, arrays: SessionArrays) -> bytes:
    """The period histogram beside the host − board clock offset."""
    fig = _figure(1, 2)
    _draw_histogram(fig.add_subplot(1, 2, 1), ev)
    _draw_clock(fig.add_subplot(1, 2, 2), arrays)
    return _png(fig)


def summary_png(ev: BoardEvaluation, arrays: SessionArrays) -> bytes:
    """Everything on one sheet: per sensor its Allan and PSD panels, then the timing row."""
    sensors = list(ev.sensors)
    rows = len(sensors) + 1
    fig = _figure(rows, 2, width_in=13.0)
    for i, s in enumerate(sensors):
        _draw_allan(fig.add_subplot(rows, 2, 2 * i + 1), ev, s)
        _draw_psd(fig.add_subplot(rows, 2, 2 * i + 2), ev, s)
    _draw_histogram(fig.add_subplot(rows, 2, 2 * rows - 1), ev)
    _draw_clock(fig.add_subplot(rows, 2, 2 * rows), arrays)
    return _png(fig)
