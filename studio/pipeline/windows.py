"""The chart and angle windows: the rolling rows the page draws, the raw history and the rate meters."""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from studio import fusion
from studio.pipeline.estimators import BOARD_FUSION
from studio.ring import RingBuffer
from studio.samples import Orientation, Sample

CHART_COLUMNS = (
    "t_s", "roll_deg", "pitch_deg", "yaw_deg",
    "accel_x_g", "accel_y_g", "accel_z_g", "gyro_x_dps", "gyro_y_dps", "gyro_z_dps",
    "mag_x_ut", "mag_y_ut", "mag_z_ut", "accel_norm_g", "mag_norm_ut",
    "raw_accel_x_g", "raw_accel_y_g", "raw_accel_z_g", "raw_gyro_x_dps", "raw_gyro_y_dps", "raw_gyro_z_dps",
    "raw_mag_x_ut", "raw_mag_y_ut", "raw_mag_z_ut", "raw_accel_norm_g", "raw_mag_norm_ut", "compass_deg",
    "host_t_s",
)
"""Columns of `StudioSnapshot.chart`, one row per sample: calibrated values, the selected estimator's
angles, then the raw values."""
CHART_INDEX: dict[str, int] = {name: i for i, name in enumerate(CHART_COLUMNS)}
"""Column number of each CHART_COLUMNS name."""

ANGLE_HISTORY_ALGORITHMS: tuple[str, ...] = (*fusion.LIVE_ALGORITHMS, BOARD_FUSION)
"""Whose angles `StudioSnapshot.angle_history` keeps, in its column order: every estimator, then the board's own."""
ANGLE_HISTORY_COLUMNS: tuple[str, ...] = ("t_s", *(f"{angle}_deg:{name}" for name in ANGLE_HISTORY_ALGORITHMS
                                                   for angle in ("roll", "pitch", "yaw")))
"""Columns of `StudioSnapshot.angle_history`: the chart time, then roll/pitch/yaw (degrees) per algorithm."""
_NAN_ANGLES = (math.nan, math.nan, math.nan)

_ANGLE_HISTORY_SLOT = {name: i for i, name in enumerate(ANGLE_HISTORY_ALGORITHMS)}

HISTORY_COLUMNS = 14
"""Columns of the raw evaluation history: t_s, seq, host_t_s, accel xyz, gyro xyz, mag xyz, pressure, temperature."""


def angle_history_index(algorithm: str) -> int:
    """Column of `algorithm`'s roll in `StudioSnapshot.angle_history` (pitch and yaw follow); KeyError if unknown."""
    return 1 + 3 * _ANGLE_HISTORY_SLOT[algorithm]


def no_angle_history() -> np.ndarray:
    out = np.empty((0, len(ANGLE_HISTORY_COLUMNS)))
    out.setflags(write=False)
    return out


def _angle_row(t_s: float, orientations: Mapping[str, Orientation]) -> list[float]:
    row = [t_s]
    for name in ANGLE_HISTORY_ALGORITHMS:
        o = orientations.get(name)
        row += _NAN_ANGLES if o is None else (o.roll_deg, o.pitch_deg, o.yaw_deg)
    return row


def _history_row(raw: Sample) -> list[float]:
    nan3 = (math.nan, math.nan, math.nan)
    return [math.nan if raw.t_s is None else raw.t_s, math.nan if raw.seq is None else float(raw.seq),
            math.nan if raw.host_t_s is None else raw.host_t_s, *(raw.accel_g or nan3), *(raw.gyro_dps or nan3),
            *(raw.mag_ut or nan3), math.nan if raw.pressure_pa is None else raw.pressure_pa,
            math.nan if raw.temperature_c is None else raw.temperature_c]


def _vectors(sample: Sample) -> list[float]:
    nan3 = (math.nan, math.nan, math.nan)
    a, g, m = sample.accel_g or nan3, sample.gyro_dps or nan3, sample.mag_ut or nan3
    return [*a, *g, *m, math.sqrt(sum(c * c for c in a)), math.sqrt(sum(c * c for c in m))]


def _chart_row(sample: Sample, raw: Sample, orientation: Orientation | None, t_offset_s: float = 0.0) -> list[float]:
    if orientation is not None:
        rpy = (orientation.roll_deg, orientation.pitch_deg, orientation.yaw_deg)
        compass = orientation.compass_deg
    else:
        rpy, compass = (math.nan, math.nan, math.nan), math.nan
    t = _sample_clock_s(sample) + t_offset_s
    host = sample.host_t_s if sample.host_t_s is not None else math.nan
    return [t, *rpy, *_vectors(sample), *_vectors(raw), compass, host]


def _sample_clock_s(sample: Sample) -> float:
    """The clock the chart's time column follows: the board's (s since its decoder's first message), else the host's."""
    return sample.t_s if sample.t_s is not None else (sample.host_t_s or math.nan)


def chart_offset_s(replay_position_s: float | None, sample_clock_s: float) -> float:
    """What to add to a fresh decoder's clock so its first sample sits at `replay_position_s` on the chart.

    A live source (no position) keeps its clock as it is. A replay's decoder restarts its board clock at
    0 after a seek; anchoring it at the recording time it started from keeps the time axis going on.
    """
    if replay_position_s is None or not math.isfinite(sample_clock_s):
        return 0.0
    return replay_position_s - sample_clock_s


class RateMeter:
    """Sample rate over the last ~2 s of board time (host time when the board has none)."""

    def __init__(self, window_s: float = 2.0) -> None:
        self.window_s = window_s
        self._times: list[float] = []

    def tick(self, host_t_s: float, board_t_s: float | None) -> None:
        t = board_t_s if board_t_s is not None else host_t_s
        if self._times and t < self._times[-1]:
            # a clock that went back is a new one (a rebooted board, a replay's decoder after a seek):
            # its times say nothing against the old clock's, which would hold the rate at 0 until it caught up
            self._times.clear()
        elif self._times and t - self._times[-1] > self.window_s:
            # a gap longer than the whole window is a new link or a restarted session (a reconnect, a replay
            # moved on), not jitter: measured against the old ticks it read "period jitter 35655.69 ms"
            self._times.clear()
        self._times.append(t)
        cutoff = t - self.window_s
        if self._times[0] < cutoff:
            keep = next(i for i, v in enumerate(self._times) if v >= cutoff)
            del self._times[:keep]

    def clear(self) -> None:
        """Forgets every tick: no rate until samples arrive again."""
        self._times.clear()

    def rate_hz(self) -> float:
        if len(self._times) < 2:
            return 0.0
        span = self._times[-1] - self._times[0]
        return (len(self._times) - 1) / span if span > 0 else 0.0

    def jitter(self) -> dict[str, float]:
        """Std and max of the sample period over the window, in ms (board time when the board has it)."""
        if len(self._times) < 3:
            return {"period_std_ms": 0.0, "period_max_ms": 0.0}
        periods = np.diff(np.asarray(self._times))
        return {"period_std_ms": float(periods.std() * 1e3), "period_max_ms": float(periods.max() * 1e3)}


class ThroughputMeter:
    """Bytes and messages per second over the last ~2 s, from the decoder's running counters."""

    def __init__(self, window_s: float = 2.0) -> None:
        self.window_s = window_s
        self._points: list[tuple[float, float, float]] = []

    def tick(self, host_t_s: float, total_bytes: float, total_messages: float) -> None:
        if self._points and host_t_s - self._points[-1][0] < 0.25:
            return
        self._points.append((host_t_s, total_bytes, total_messages))
        while len(self._points) > 2 and host_t_s - self._points[0][0] > self.window_s:
            self._points.pop(0)

    def clear(self) -> None:
        """Forgets every point: a new link's counters start again at 0."""
        self._points.clear()

    def rates(self) -> dict[str, float]:
        if len(self._points) < 2:
            return {"bytes_per_s": 0.0, "messages_per_s": 0.0}
        (t0, b0, m0), (t1, b1, m1) = self._points[0], self._points[-1]
        span = max(t1 - t0, 1e-9)
        return {"bytes_per_s": (b1 - b0) / span, "messages_per_s": (m1 - m0) / span}


class ChartWindows:
    """The chart rows, the angle history (row for row with the chart), the raw magnetometer points, the raw
    evaluation history and the sample rate. Changed and read under the pipeline's lock."""

    def __init__(self, chart_rows: int, mag_points: int, history_rows: int) -> None:
        self.chart = RingBuffer(chart_rows, len(CHART_COLUMNS))
        self.angles = RingBuffer(chart_rows, len(ANGLE_HISTORY_COLUMNS))
        """Every algorithm's angles, appended and cleared with `chart`: its rows are the chart's, one for one."""
        self.mag_raw = RingBuffer(mag_points, 3)
        self.history = RingBuffer(history_rows, HISTORY_COLUMNS)
        self.rate = RateMeter()
        self._chart_decoder: object | None = None
        """The decoder whose clock `_chart_offset_s` was anchored for (a seek brings a new one, its clock at 0)."""
        self._chart_offset_s = 0.0
        """Added to a sample's clock for the chart's time column: the replay position its decoder started at."""
        self._chart_anchor_clock_s = math.inf
        """The clock of the sample the offset was anchored at (a lower one is a restarted clock)."""

    def clear_chart(self) -> None:
        """Empties the chart window and the angle history together: they stay row for row."""
        self.chart.clear()
        self.angles.clear()

    def clear(self) -> None:
        """Empties every window (a new source), the sample rate and its jitter included."""
        self.clear_chart()
        self.rate.clear()
        self.mag_raw.clear()
        self.history.clear()

    def rows(self, sample: Sample, raw: Sample, orientations: Mapping[str, Orientation], selected: str,
             device: Any) -> tuple[list[float], list[float], list[float]]:
        """The chart row (the `selected` algorithm's angles), the angle-history row and the history row
        for one sample; computed on the reader thread outside the lock, appended with `append`."""
        row = _chart_row(sample, raw, orientations.get(selected), self._chart_time_offset_s(sample, device))
        return row, _angle_row(row[0], orientations), _history_row(raw)

    def append(self, rows: tuple[list[float], list[float], list[float]], sample: Sample, raw: Sample,
               now_s: float, charted: bool = True) -> None:
        """Appends one sample's rows; `charted` False keeps it off the chart (a replay seek's lead-in: the
        chart begins at the position sought, the estimators have settled on it)."""
        chart, angles, history = rows
        if charted:
            self.chart.append(chart)
            self.angles.append(angles)
        self.history.append(history)
        if raw.mag_ut is not None:
            self.mag_raw.append(raw.mag_ut)
        self.rate.tick(sample.host_t_s if sample.host_t_s is not None else now_s, sample.t_s)

    def _chart_time_offset_s(self, sample: Sample, device: Any) -> float:
        """The chart time offset for `sample`, anchored again whenever the device's decoder changes (a seek, a connect)."""
        decoder = getattr(device, "decoder", None)  # a scripted test device has none
        clock_s = _sample_clock_s(sample)
        # Samples decoded before a seek may still be waiting: the first one from the new decoder shows
        # itself by a clock below the anchor's (it starts again at 0), and moves the anchor to itself.
        if decoder is not self._chart_decoder or clock_s < self._chart_anchor_clock_s:
            self._chart_decoder = decoder
            self._chart_anchor_clock_s = clock_s
            transport = getattr(device, "transport", None)
            # what is played now, not the position a seek's lead-in is heading for
            position = getattr(transport, "played_s", None) if hasattr(transport, "seek") else None
            self._chart_offset_s = chart_offset_s(position, clock_s)
        return self._chart_offset_s

    def history_arrays(self, last: int | None = None):
        """The raw evaluation history (the newest `last` samples, or all) as `SessionArrays` (a copy)."""
        from studio.analysis.session import SessionArrays

        h = self.history.view() if last is None else self.history.tail(last)
        return SessionArrays(h[:, 0], h[:, 1], h[:, 2], h[:, 3:6], h[:, 6:9], h[:, 9:12], h[:, 12], h[:, 13])
