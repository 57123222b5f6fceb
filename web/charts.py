"""Rolling uPlot charts of the pipeline's chart window: angles (other algorithms' overlaid), the sensors, link rate."""

from __future__ import annotations

from collections import deque

import numpy as np
import viser
import viser.uplot

from studio.pipeline import ANGLE_HISTORY_ALGORITHMS, CHART_INDEX as _COL, angle_history_index
from web.compare import ghost_colour

MAX_POINTS = 500
"""Points per series sent to the browser; the window is thinned to this (uPlot data is float64)."""

_XYZ = ("#e03131", "#2f9e44", "#1971c2")

ANGLE_RANGES = {
    # (yaw/compass range, pitch range, roll range), per DESIGN's frames
    "NED": ((0.0, 360.0), (-90.0, 90.0), (-180.0, 180.0)),
    "Android": ((0.0, 360.0), (-180.0, 180.0), (-90.0, 90.0)),
    "Win8": ((0.0, 360.0), (-180.0, 180.0), (-90.0, 90.0)),
}

TURN_DEG = 360.0

DRAWN_RANGES_DEG = {"yaw_deg": (0.0, 360.0), "pitch_deg": (-180.0, 180.0), "roll_deg": (-180.0, 180.0)}
"""Where each angle column is drawn: the widest range it has in any frame of ANGLE_RANGES (a ±90° angle
never comes near a wrap, so treating every angle as wrapping is safe and needs no frame)."""


def unwrap_deg(values_deg: np.ndarray, period_deg: float = TURN_DEG) -> np.ndarray:
    """The angle series with every step taken the short way round: no step exceeds half a period.

    NaN samples stay NaN and are stepped over, so a gap in the orientation does not reset the turn count.
    """
    out = np.array(values_deg, dtype=float)
    ok = np.flatnonzero(np.isfinite(out))
    if len(ok) < 2:
        return out
    steps = np.diff(out[ok])
    turns = np.round((steps - ((steps + period_deg / 2.0) % period_deg - period_deg / 2.0)) / period_deg)
    # whole turns added, never a sum of steps: a series that does not wrap comes back bit for bit
    out[ok] -= np.concatenate(([0.0], np.cumsum(turns))) * period_deg
    return out


def continuous_angle_deg(values_deg: np.ndarray, range_deg: tuple[float, float]) -> np.ndarray:
    """An angle as drawn: unwrapped, then moved by whole turns so the newest sample lies in `range_deg`.

    uPlot draws a NaN as a line to the next point (it breaks lines only at nulls, which viser's float
    arrays cannot carry), so a wrap cannot be drawn as a gap; drawn this way the line leaves the fixed
    axis through one edge instead of striking down to the other, and the newest value reads true.
    """
    lo, hi = range_deg
    period = hi - lo
    out = unwrap_deg(values_deg, period)
    finite = out[np.isfinite(out)]
    if len(finite):
        out -= np.floor((finite[-1] - lo) / period) * period
    return out


def thin(rows: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray:
    """Every k-th row so that at most `max_points` remain (the newest row always kept)."""
    if len(rows) <= max_points:
        return rows
    step = int(np.ceil(len(rows) / max_points))
    return rows[len(rows) - 1 - np.arange(0, len(rows), step)[::-1]]


def _series(labels: tuple[str, ...], colours: tuple[str, ...]) -> tuple:
    return (viser.uplot.Series(label="t [s]"),) + tuple(
        viser.uplot.Series(label=label, stroke=colour, width=1.5) for label, colour in zip(labels, colours))


class _Chart:
    columns: tuple[str, ...] = ()

    def __init__(self, gui, title: str, labels: tuple[str, ...], colours: tuple[str, ...],
                 y_range: tuple[float, float] | None = None) -> None:
        empty = tuple(np.zeros(2) for _ in range(len(labels) + 1))
        scales = {"x": viser.uplot.Scale(time=False, auto=True)}
        scales["y"] = viser.uplot.Scale(range=y_range) if y_range else viser.uplot.Scale(auto=True)
        self.handle = gui.add_uplot(data=empty, series=_series(labels, colours), scales=scales,
                                    legend=viser.uplot.Legend(show=True), aspect=2.0, title=title)
        self.points = 0

    def update(self, chart: np.ndarray, columns: tuple[str, ...] | None = None, shared: dict | None = None) -> None:
        """Draws `columns` of `chart`; `shared` (one dict per snapshot) lends the arrays another tab's chart of
        the same columns already computed from it, so that sixty tabs compute them once."""
        columns = columns or self.columns
        data = self._shared_data(shared, (type(self).__name__, columns), lambda: self._data(chart, columns))
        if data is not None:
            self.handle.data = data

    def _shared_data(self, shared: dict | None, key: tuple, compute):
        if shared is None:
            return compute()
        if key not in shared:
            shared[key] = compute()
        data = shared[key]
        self.points = 0 if data is None else len(data[0])
        return data

    def _data(self, chart: np.ndarray, columns: tuple[str, ...], more=None) -> tuple | None:
        """x, then each of `columns` as drawn, on the rows where the first is drawable, thinned; then the
        series `more(drawable)` gives (a mask of the chart's rows) on the same rows. None while fewer than
        two rows are drawable."""
        if len(chart) == 0:
            return None
        drawable = ~np.isnan(chart[:, _COL[columns[0]]])
        rows = chart[drawable]
        if len(rows) < 2:
            return None
        # unwrapped before thinning, so that a wrap between two kept rows is still seen
        series = [self.drawn(c, rows[:, _COL[c]]) for c in columns]
        if more is not None:
            series += more(drawable)
        keep = thin(np.arange(len(rows)))
        self.points = len(keep)
        return (rows[keep, _COL["t_s"]],) + tuple(v[keep] for v in series)

    def drawn(self, column: str, values: np.ndarray) -> np.ndarray:
        """The values of `column` as this chart draws them (as they are, unless a subclass says otherwise)."""
        return values


OVERLAY_WIDTH_PX = 1.0
"""Line width of an overlaid algorithm's angles, CSS px (the selected algorithm's are 1.5)."""
OVERLAY_DASH_PX = {"yaw_deg": (8.0, 4.0), "pitch_deg": (4.0, 3.0), "roll_deg": (1.5, 3.0)}
"""Dash pattern (on, off; CSS px) per overlaid angle: one algorithm's three lines share its colour, so the
dashes tell its yaw, pitch and roll apart."""
_ANGLE_OFFSET = {"roll_deg": 0, "pitch_deg": 1, "yaw_deg": 2}  # within an algorithm's history columns


def overlay_series(name: str) -> tuple:
    """uPlot series of an overlaid algorithm: its yaw, pitch, roll in its ghost colour, thin and dashed."""
    colour = "#%02x%02x%02x" % ghost_colour(name)
    return tuple(viser.uplot.Series(label=f"{label} · {name}", stroke=colour, width=OVERLAY_WIDTH_PX,
                                    dash=OVERLAY_DASH_PX[column])
                 for label, column in zip(("yaw", "pitch", "roll"), AnglesChart.columns))


class AnglesChart(_Chart):
    """Yaw (or the Win8 compass), pitch and roll in degrees, in the frame's conventions; other algorithms'
    angles overlaid on request, in their ghost colours."""

    columns = ("yaw_deg", "pitch_deg", "roll_deg")

    def __init__(self, gui) -> None:
        super().__init__(gui, "Yaw / pitch / roll [deg]", ("yaw", "pitch", "roll"), _XYZ, (-180.0, 360.0))
        self.base_series = _series(("yaw", "pitch", "roll"), _XYZ)
        self.overlaid: tuple[str, ...] = ()
        """The algorithms whose series the chart holds now, after the selected one's."""

    def drawn(self, column: str, values: np.ndarray) -> np.ndarray:
        return continuous_angle_deg(values, DRAWN_RANGES_DEG[column])

    def update(self, chart: np.ndarray, history: np.ndarray | None = None, overlay=(),
               selected: str | None = None, shared: dict | None = None) -> None:
        """Draws the selected algorithm's angles from `chart` and, from `history` (StudioSnapshot.angle_history,
        row for row with `chart`), those of each `overlay` name but `selected`; `shared` as in _Chart.update."""
        names = () if history is None else tuple(
            n for n in dict.fromkeys(overlay) if n != selected and n in ANGLE_HISTORY_ALGORITHMS)
        wanted = [(name, c) for name in names for c in self.columns]

        def overlaid(drawable: np.ndarray) -> list[np.ndarray]:
            # only the overlaid columns are copied: the whole history is every algorithm's
            past = _row_for_row(history[:, [angle_history_index(n) + _ANGLE_OFFSET[c] for n, c in wanted]],
                                len(chart))[drawable]
            return [self.drawn(c, past[:, i]) for i, (_name, c) in enumerate(wanted)]

        data = self._shared_data(shared, ("angles", names),
                                 lambda: self._data(chart, self.columns, overlaid if names else None))
        if names != self.overlaid:
            self._change_series(names, data)
        elif data is not None:
            self.handle.data = data

    def _change_series(self, names: tuple[str, ...], data: tuple | None) -> None:
        """Swaps the series set, never leaving the page more series than data arrays (uPlot reads
        data[i] for every series i, and ignores arrays beyond its series)."""
        series = self.base_series + tuple(s for name in names for s in overlay_series(name))
        if data is None:
            data = tuple(np.zeros(2) for _ in series)
        if len(names) > len(self.overlaid):
            self.handle.data = data
            self.handle.series = series
        else:
            self.handle.series = series
            self.handle.data = data
        self.overlaid = names


def _row_for_row(history: np.ndarray, rows: int) -> np.ndarray:
    """The newest `rows` rows of `history` (NaN rows in front when it holds fewer): both buffers take a row
    per sample, so their tails are the same samples."""
    if len(history) >= rows:
        return history[len(history) - rows:]
    return np.vstack((np.full((rows - len(history), history.shape[1]), np.nan), history))


class SensorChart(_Chart):
    """One sensor's x, y, z and magnitude, calibrated or raw."""

    SENSORS = {
        "accel": ("Accelerometer [g]", "accel_{}_g", "accel_norm_g", "|g|"),
        "gyro": ("Gyroscope [°/s]", "gyro_{}_dps", None, None),
        "mag": ("Magnetometer [µT]", "mag_{}_ut", "mag_norm_ut", "|B|"),
    }

    def __init__(self, gui, sensor: str) -> None:
        title, pattern, norm, norm_label = self.SENSORS[sensor]
        labels = ("x", "y", "z") + ((norm_label,) if norm else ())
        colours = _XYZ + (("#333333",) if norm else ())
        super().__init__(gui, title, labels, colours)
        self.base = tuple(pattern.format(a) for a in "xyz") + ((norm,) if norm else ())
        self.raw = False

    def update(self, chart: np.ndarray, columns=None, shared: dict | None = None) -> None:
        cols = tuple(("raw_" + c) if self.raw else c for c in self.base)
        super().update(chart, cols, shared)


class RateChart:
    """The measured sample rate and error count over the last minute of refreshes."""

    def __init__(self, gui, history: int = 240) -> None:
        self.t = deque(maxlen=history)
        self.rate = deque(maxlen=history)
        self.errors = deque(maxlen=history)
        self.handle = gui.add_uplot(
            data=(np.zeros(2), np.zeros(2), np.zeros(2)),
            series=_series(("rate [Hz]", "errors"), ("#1971c2", "#e03131")),
            scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
            legend=viser.uplot.Legend(show=True), aspect=2.5, title="Link")

    def update(self, host_t_s: float, rate_hz: float, errors: int) -> None:
        self.t.append(host_t_s)
        self.rate.append(rate_hz)
        self.errors.append(float(errors))
        if len(self.t) >= 2:
            t0 = self.t[0]
            self.handle.data = (np.array(self.t) - t0, np.array(self.rate), np.array(self.errors))
