"""A whole board evaluation: samples → per-sensor noise, timing health and datasheet checks, as one value.

`evaluate(arrays)` is what `studio noise` and `studio report` print; `SessionArrays.from_samples`
turns the `Sample` list of `studio.sources.load_samples` into the column arrays the pure analysis
functions take (the web view can build one from its ring buffers instead).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from studio.analysis.datasheets import DEFAULT_TOLERANCE_PCT, VERDICT_CONFIDENCE, Check, DatasheetFigure, compare
from studio.analysis.noise import NoiseParams, SensorNoise, estimate_rate_hz, sensor_noise
from studio.analysis.timing import TimingHealth, TimingParams, timing_health
from studio.analysis.uncertainty import verdict_intervals
from studio.samples import Sample

VECTOR_SENSORS = (("accel", "accel_g"), ("gyro", "gyro_dps"), ("mag", "mag_ut"))


@dataclass(frozen=True, slots=True)
class SessionArrays:
    """Column arrays of a session, NaN where a sample had no reading (vectors are N×3)."""

    t_s: np.ndarray
    seq: np.ndarray
    """float, NaN where the sample had no sequence number."""
    host_t_s: np.ndarray
    accel_g: np.ndarray
    gyro_dps: np.ndarray
    mag_ut: np.ndarray
    pressure_pa: np.ndarray
    temperature_c: np.ndarray

    @classmethod
    def from_samples(cls, samples: Sequence[Sample]) -> "SessionArrays":
        n = len(samples)

        def scalar(attr: str) -> np.ndarray:
            return np.array([np.nan if getattr(s, attr) is None else float(getattr(s, attr)) for s in samples],
                            dtype=float).reshape(n)

        def vector(attr: str) -> np.ndarray:
            nan3 = (np.nan, np.nan, np.nan)
            return np.array([getattr(s, attr) or nan3 for s in samples], dtype=float).reshape(n, 3)

        return cls(scalar("t_s"), scalar("seq"), scalar("host_t_s"), vector("accel_g"), vector("gyro_dps"),
                   vector("mag_ut"), scalar("pressure_pa"), scalar("temperature_c"))

    def __len__(self) -> int:
        return len(self.t_s)

    def skip(self, start_s: float) -> "SessionArrays":
        """The session without its first `start_s` seconds of board time (warm-up, settling)."""
        if start_s <= 0 or not np.isfinite(self.t_s).any():
            return self
        return self._rows(~(self.t_s < np.nanmin(self.t_s) + start_s))

    def board_time_s(self, rate_hz: float | None = None) -> np.ndarray:
        """Board time of each sample, s: `t_s`, or sample index / `rate_hz` when the session has no board
        timestamps at all (all NaN when it has neither)."""
        if np.isfinite(self.t_s).any() or rate_hz is None:
            return self.t_s
        return np.arange(len(self.t_s)) / rate_hz

    def span(self, start_s: float, end_s: float, rate_hz: float | None = None,
             origin_s: float = 0.0) -> "SessionArrays":
        """The samples whose board time (`board_time_s(rate_hz)`) minus `origin_s` is within [start_s, end_s];
        samples with no board time are left out."""
        t = self.board_time_s(rate_hz) - origin_s
        with np.errstate(invalid="ignore"):
            return self._rows((t >= start_s) & (t <= end_s))

    def _rows(self, keep: np.ndarray) -> "SessionArrays":
        return SessionArrays(*(getattr(self, f)[keep] for f in self.__dataclass_fields__))

    def sensor_rows(self, sensor: str) -> np.ndarray:
        """Boolean mask of the samples that carry a finite reading of `sensor`."""
        v = self.pressure_pa if sensor == "pressure" else getattr(self, dict(VECTOR_SENSORS)[sensor])
        return np.isfinite(v) if v.ndim == 1 else np.isfinite(v).all(axis=1)

    def sensor_values(self, sensor: str) -> np.ndarray:
        return self.pressure_pa if sensor == "pressure" else getattr(self, dict(VECTOR_SENSORS)[sensor])


@dataclass(frozen=True, slots=True)
class BoardEvaluation:
    """Every figure of a session."""

    sensors: Mapping[str, SensorNoise]
    timing: TimingHealth
    sensor_timing: Mapping[str, TimingHealth]
    checks: tuple[Check, ...] = ()
    notes: tuple[str, ...] = ()
    """Session-level caveats (no timestamps, sensor too short to analyse...)."""
    tolerance_pct: float = DEFAULT_TOLERANCE_PCT

    def figures_json(self, curves: bool = False) -> dict[str, Any]:
        """The sensor objects of the contract, without checks (what `compare` reads)."""
        out: dict[str, Any] = {}
        for name, noise in self.sensors.items():
            obj = noise.to_json(curves)
            st = self.sensor_timing.get(name)
            if st is not None and st.rate_hz is not None:
                obj["rate_hz"] = st.rate_hz
            out[name] = obj
        return out

    def to_json(self, curves: bool = False) -> dict[str, Any]:
        """DESIGN.md's `studio noise --json` object: a key per sensor present and `timing`.

        Each sensor object also carries its `checks` (datasheet comparisons of that sensor's figures);
        session-level notes go into `timing.notes`.
        """
        out = self.figures_json(curves)
        for name, obj in out.items():
            obj["checks"] = [c.to_json() for c in self.checks if c.key.partition(".")[0] == name]
        timing = self.timing.to_json()
        timing["notes"] = list(self.notes) + [c.note for c in self.checks
                                              if c.passed is None and c.key.partition(".")[0] not in out]
        if curves:
            timing["histogram"] = self.timing.histogram.to_json()
        out["timing"] = timing
        return out


def evaluate(arrays: SessionArrays, datasheet: Iterable[DatasheetFigure] = (),
             tolerance_pct: float = DEFAULT_TOLERANCE_PCT,
             rate_hz: float | None = None, params: NoiseParams = NoiseParams(),
             timing_params: TimingParams = TimingParams(), unreliable: Iterable[str] = ()) -> BoardEvaluation:
    """Noise of every sensor present, timing of the stream and of each sensor, and the datasheet checks.

    `rate_hz` overrides the sample rate (needed when the source has no board timestamps). A sensor with
    too few readings is left out with a note, never an exception. The checks are judged on the figures'
    intervals (`studio.analysis.uncertainty`); `unreliable` figure keys are inconclusive.
    """
    notes: list[str] = []
    has_time = np.isfinite(arrays.t_s).sum() >= 2
    if not has_time:
        notes.append("no board timestamps: timing figures are empty"
                     + ("" if rate_hz is not None else "; give the sample rate (--rate) to analyse noise"))
    seq = arrays.seq if np.isfinite(arrays.seq).any() else None
    host = arrays.host_t_s if np.isfinite(arrays.host_t_s).any() else None
    timing = timing_health(arrays.t_s, seq, host, rate_hz, timing_params)
    sensors: dict[str, SensorNoise] = {}
    sensor_timing: dict[str, TimingHealth] = {}
    for name in ("accel", "gyro", "mag", "pressure"):
        rows = arrays.sensor_rows(name)
        if not rows.any():
            continue
        t = arrays.t_s[rows]
        sensor_rate = rate_hz if rate_hz is not None else estimate_rate_hz(t)
        if sensor_rate is None:
            notes.append(f"{name}: no usable timestamps, so no sample rate; figures skipped")
            continue
        if rows.sum() < 16:
            notes.append(f"{name}: only {int(rows.sum())} readings; at least 16 are needed for noise figures")
            continue
        temps = arrays.temperature_c[rows] if np.isfinite(arrays.temperature_c[rows]).any() else None
        if has_time:
            sensor_timing[name] = timing_health(t, None, None, rate_hz, timing_params)
        try:
            sensors[name] = sensor_noise(name, t, arrays.sensor_values(name)[rows], temps, sensor_rate, params)
        except ValueError as exc:
            notes.append(f"{name}: {exc}")
    ev = BoardEvaluation(sensors, timing, sensor_timing, (), tuple(notes), tolerance_pct)
    intervals: dict = {}
    for noise in sensors.values():
        intervals.update(verdict_intervals(noise, VERDICT_CONFIDENCE, params.allan))
    t = arrays.board_time_s(rate_hz)
    record_s = float(np.nanmax(t) - np.nanmin(t)) if np.isfinite(t).sum() >= 2 else None
    checks = tuple(compare(ev.figures_json(), datasheet, tolerance_pct, intervals=intervals, record_s=record_s,
                           unreliable=unreliable))
    return BoardEvaluation(sensors, timing, sensor_timing, checks, tuple(notes), tolerance_pct)


def session_summary(arrays: SessionArrays) -> dict[str, Any]:
    """Counts for a report header: samples, duration and readings per sensor."""
    t = arrays.t_s[np.isfinite(arrays.t_s)]
    return {
        "samples": len(arrays),
        "duration_s": float(np.ptp(t)) if len(t) else None,
        "readings": {name: int(arrays.sensor_rows(name).sum()) for name in ("accel", "gyro", "mag", "pressure")},
        "temperature_span_c": (float(np.nanmax(arrays.temperature_c) - np.nanmin(arrays.temperature_c))
                               if np.isfinite(arrays.temperature_c).any() else None),
    }
