"""Finding the longest span of a recording in which the board lay still, so that only it is evaluated as noise.

A noise evaluation assumes the board did not move: a phone picked up at the end of a recording turns
its gyro "noise" into hundreds of times the datasheet figure. The rule, per sensor that can see motion
(gyroscope, accelerometer; the magnetometer when the record has neither):

1. Over a centred moving window of `window_s` and at least `window_samples` samples (so that a 1 Hz
   record's window holds enough readings to have a deviation), the standard deviation of every axis
   (`studio.analysis.windows.moving_stats`).
2. The white-noise floor of each axis is the `floor_quantile` quantile of those windowed deviations
   (the quietest windows), never below the axis's resolution (its smallest step between samples).
   Robust as long as at least that fraction of the record is still.
3. A window is still when every axis's deviation is at most `std_factor` × its floor and, for the
   gyroscope, the window mean is within `rate_factor` × the floor of the rest offset: a steady turn
   has a small deviation but a mean away from the offset. The offset is local, the median mean of the
   still windows within `offset_window_s`, so a bias that wanders slowly over hours (temperature,
   flicker, an oscillator's drift) is followed rather than taken for a turn.
4. A sample is still when every sensor judges its window still. Runs of still samples are cut at time
   gaps longer than `max_gap_s` (the board may have moved unseen), trimmed by `trim_s` where they meet
   motion or a gap, and the longest one is the still span.

It refuses (`StillSpan.reason`) when the quietest windows are already louder than any MEMS part at rest
(`gyro_floor_max_mdps_rthz`, `accel_floor_max_ug_rthz`: the board may never have been still), or when
the board moved and no still span lasts `min_span_s`. A span shorter than `reliable_span_s` is
evaluated with a warning (`span_warnings`, `unreliable_figures`): its σ is valid, its random walks are not. A record that never moved is used whole, however
short (`span_warnings` says which figures it is too short for); so is one with neither gyroscope nor
accelerometer, or too short for one window, with a note saying stillness was not judged.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from studio.analysis.allan import AllanParams
from studio.analysis.noise import estimate_rate_hz
from studio.analysis.windows import moving_stats, runs

ARW_TAU_S = 1.0
"""IEEE Std 952 reads the random walk (ARW, VRW) at τ = 1 s."""
RRW_TAU_S = 3.0
"""…and the rate random walk at τ = 3 s."""
MOVES_LISTED = 5
"""Moves named one by one in a summary; the rest are counted."""
MIN_SPAN_SAMPLES = 16
"""The fewest samples a still span is evaluated on (the noise figures' own minimum)."""


@dataclass(frozen=True, slots=True)
class StillParams:
    """How still spans are found. Defaults suit a MEMS IMU at 25-1000 Hz."""

    window_s: float = 1.0
    """Moving window for the deviation and mean, s (default 1.0). Motion reaches half a window into the
    still data on each side of it. Longer: a steadier floor and verdict, but more still data lost around
    each move; shorter: noisier verdicts, brief jolts may hide in the deviation of a slow turn."""
    window_samples: int = 25
    """A window also holds at least this many samples (default 25), whatever `window_s` says: the
    deviation of k samples scatters by about 1/√(2k), ±14 % at 25, so a 1 Hz record is judged on 25 s
    windows rather than on one sample each. Raising steadies the verdict of slow records; lowering lets
    their short moves show."""
    offset_window_s: float = 120.0
    """Gyroscope only: the rest offset a window mean is compared with is the median mean of the still
    windows within this span around it, s (default 120; at least 9 windows). Raising lets a steady turn
    of up to half of it show, but a bias wandering faster than it may look like a turn; lowering follows a
    faster wander but hides turns longer than half of it."""
    floor_quantile: float = 0.1
    """Quantile of the windowed deviations taken as the white-noise floor (default 0.1, the quietest
    tenth). Raising it tolerates records that are mostly moving less well; lowering it below the
    scatter of the deviation (≈ 1/√(2·samples per window)) makes ordinary noise look like motion."""
    std_factor: float = 3.0
    """A window is still while every axis's deviation is at most this many floors (default 3.0). The
    deviation of still white noise scatters by about 1/√(2·samples per window), ±7 % at 100 Hz, ±14 %
    at 25 Hz, and more for a part quantised near its noise; a pick-up raises it tens of times. Raising
    admits gentle handling and vibration; lowering cuts still spans at noise bursts."""
    rate_factor: float = 3.0
    """Gyroscope only: a window is still while its mean is within this many floors of the rest offset
    (default 3.0). Catches steady turns the deviation cannot see. Raising admits slow turns; lowering
    cuts spans where the gyro offset wanders with temperature."""
    gyro_floor_max_mdps_rthz: float | None = 100.0
    """Largest plausible gyro noise density at rest, mdps/√Hz (default 100: four times the FXAS21002's
    25). When even the quietest windows are louder, the board may never have been still and nothing is
    evaluated. None: no bound (raw counts, unknown units)."""
    accel_floor_max_ug_rthz: float | None = 1000.0
    """Largest plausible accelerometer noise density at rest, µg/√Hz (default 1000: eight times the
    FXOS8700's 126). None: no bound."""
    mag_floor_max_nt_rthz: float | None = None
    """Largest plausible magnetometer noise density at rest, nT/√Hz, for a record judged on its
    magnetometer alone (default None: no bound, the parts and their filters differ too widely)."""
    reliable_span_s: float = 10.0
    """A still span shorter than this is evaluated with a warning, s (default 10: the ARW at τ = 1 s needs
    τ up to a tenth of the span): σ and the density are valid, the random walks are marked unreliable."""
    min_span_s: float = 5.0
    """Shortest still span evaluated when the board moved, s (default 5). Below it the evaluation is
    refused: a few seconds between moves are mostly settling, and σ over them misses the noise below
    1/(span) Hz. Lowering accepts σ of shorter pauses; raising demands longer still recordings."""
    trim_s: float = 0.5
    """Dropped from an end of the span that meets motion or a gap, s (default 0.5), on top of the half
    window: the settling before a pick-up and after a put-down. Not applied at the record's own ends."""
    max_gap_s: float = 1.0
    """A time gap longer than this ends a span, s (default 1.0): the board may have moved during it."""


@dataclass(frozen=True, slots=True)
class StillSpan:
    """The still span of a recording (times in the time base it was given), what was left out and why."""

    start_s: float | None
    """First sample of the span, s; None when there is no span at all (`reason` says why)."""
    end_s: float | None
    """Last sample of the span, s."""
    record_start_s: float | None = None
    record_end_s: float | None = None
    start_index: int = 0
    """Row of the first sample of the span in the arrays given."""
    stop_index: int = 0
    """One past the row of its last sample."""
    moved_s: tuple[tuple[float, float], ...] = ()
    """(start, end) of each stretch where the board moved, s (half a window wider than the move)."""
    judged_by: tuple[str, ...] = ()
    """The sensors stillness was judged on ("gyro", "accel"); empty when it was not judged."""
    notes: tuple[str, ...] = ()
    """Plain-language caveats (samples without time, stillness not judged...)."""
    reason: str | None = None
    """Why no span may be evaluated, in plain words; None when the span is usable."""
    floors: dict[str, tuple[float, ...]] = field(default_factory=dict)
    """The white-noise floor per axis of each judged sensor (its own unit: g, °/s, µT)."""

    @property
    def usable(self) -> bool:
        return self.reason is None and self.start_s is not None

    @property
    def duration_s(self) -> float:
        return 0.0 if self.start_s is None or self.end_s is None else self.end_s - self.start_s

    @property
    def record_s(self) -> float:
        if self.record_start_s is None or self.record_end_s is None:
            return 0.0
        return self.record_end_s - self.record_start_s

    @property
    def fraction(self) -> float:
        """The span's share of the record (0 when there is no span)."""
        return self.duration_s / self.record_s if self.record_s > 0 else (1.0 if self.usable else 0.0)

    def moves_text(self) -> str:
        """'12.0–14.5 s, 30.1–31.0 s' (at most `MOVES_LISTED`, then a count)."""
        listed = ", ".join(f"{a:.1f}–{b:.1f} s" for a, b in self.moved_s[:MOVES_LISTED])
        more = len(self.moved_s) - MOVES_LISTED
        return listed + (f" and {more} more" if more > 0 else "")

    def summary(self) -> str:
        """One plain sentence: which span is evaluated, and where the board moved."""
        if not self.usable:
            return self.reason or "no still span"
        where = (f"{self.start_s:.1f}–{self.end_s:.1f} s ({self.duration_s:.1f} s of {self.record_s:.1f} s)")
        if not self.judged_by:
            return f"evaluated the whole record, {where}: whether the board moved was not judged"
        if self.moved_s:
            return f"evaluated the still span {where}; the board moved at {self.moves_text()} (left out)"
        return f"evaluated the still span {where}: the board did not move"


def span_warnings(duration_s: float, allan: AllanParams = AllanParams(),
                  bias_instability_taus_s: tuple[float, ...] = ()) -> tuple[str, ...]:
    """Plain-language warnings for figures a span of `duration_s` is too short to measure.

    The Allan curve reaches τ = `allan.max_tau_frac` × the span, so the random walk (τ = 1 s) needs a span
    of 1 s / max_tau_frac, the rate random walk (τ = 3 s) 3 s / max_tau_frac. `bias_instability_taus_s`
    are the τ of the Allan minima found (not those at the curve's end, which have their own note); a
    minimum within half a decade of the longest τ may not be the true one.
    """
    out: list[str] = []
    if not (duration_s > 0 and math.isfinite(duration_s)):
        return ("the span has no duration: no Allan figure can be measured",)
    longest = duration_s * allan.max_tau_frac
    for tau, what in ((ARW_TAU_S, "the random walk (ARW, VRW), read at τ = 1 s"),
                      (RRW_TAU_S, "the rate random walk, read at τ = 3 s")):
        need = tau / allan.max_tau_frac
        if duration_s < need:
            out.append(f"the span is {duration_s:.1f} s: {what}, needs at least {need:g} s of still data "
                       f"(τ reaches {allan.max_tau_frac:g} × the span), so it is marked unreliable "
                       "(extrapolated or missing); σ and the noise density are valid")
    near = [t for t in bias_instability_taus_s if t * math.sqrt(10) > longest]
    if near:
        out.append(f"the bias-instability minimum (τ = {max(near):.3g} s) is close to the longest τ the "
                   f"{duration_s:.1f} s span allows ({longest:.3g} s): a longer still span may find it lower")
    return tuple(out)


RANDOM_WALK_FIGURES = ("arw_deg_rthr", "vrw_mps_rthr")
"""The figures read at τ = `ARW_TAU_S` (`studio noise --json` keys)."""
RATE_RANDOM_WALK_FIGURES = ("rrw_dph_rthr",)
"""The figures read at τ = `RRW_TAU_S`."""


def unreliable_figures(duration_s: float, allan: AllanParams = AllanParams()) -> tuple[str, ...]:
    """The `studio noise --json` figure keys a span of `duration_s` is too short to measure (see
    `span_warnings`): the random walks when the Allan curve does not reach τ = 1 s, the rate random walk
    when it does not reach 3 s."""
    longest = duration_s * allan.max_tau_frac if math.isfinite(duration_s) else 0.0
    out: tuple[str, ...] = ()
    if not longest >= ARW_TAU_S:
        out += RANDOM_WALK_FIGURES
    if not longest >= RRW_TAU_S:
        out += RATE_RANDOM_WALK_FIGURES
    return out


def _axis_resolution(x: np.ndarray) -> np.ndarray:
    """Smallest step between successive samples per axis (the LSB of a quantised part; ~0 otherwise)."""
    if len(x) < 2:
        return np.zeros(x.shape[1])
    d = np.abs(np.diff(x, axis=0))
    d[~(d > 0)] = np.inf
    step = d.min(axis=0)
    return np.where(np.isfinite(step), step, 0.0)


def _rate_hz(t: np.ndarray) -> float | None:
    """`estimate_rate_hz`, None also when the periods are too small to give a finite rate."""
    with np.errstate(over="ignore", divide="ignore"):
        rate = estimate_rate_hz(t)
    return rate if rate is not None and math.isfinite(rate) else None


@dataclass(frozen=True, slots=True)
class _Verdict:
    """One sensor's stillness per row of the finite-time samples, or why it could not judge."""

    still: np.ndarray | None
    floor: np.ndarray | None = None
    problem: str | None = None
    refuse: bool = False


def _judge(name: str, t: np.ndarray, x: np.ndarray, params: StillParams) -> _Verdict:
    rows = np.isfinite(x).all(axis=1)
    idx = np.flatnonzero(rows)
    rate = _rate_hz(t[idx])
    if rate is None or len(idx) < 3:
        return _Verdict(None, problem=f"{name}: too few timed readings to judge stillness")
    w = window_samples(rate, params)
    if len(idx) < 0.5 * w:
        return _Verdict(None, problem=f"{name}: {len(idx)} readings is shorter than the {w}-sample "
                                      f"stillness window, so stillness was not judged")
    mean, std = moving_stats(x[idx], w)
    ok = np.isfinite(std).all(axis=1)
    if not ok.any():
        return _Verdict(None, problem=f"{name}: no complete stillness window, so stillness was not judged")
    floor = np.maximum(np.quantile(std[ok], params.floor_quantile, axis=0), _axis_resolution(x[idx]))
    bound, scale, unit, label = {
        "gyro": (params.gyro_floor_max_mdps_rthz, 1e3, "mdps/√Hz", "gyroscope"),
        "accel": (params.accel_floor_max_ug_rthz, 1e6, "µg/√Hz", "accelerometer"),
        "mag": (params.mag_floor_max_nt_rthz, 1e3, "nT/√Hz", "magnetometer")}[name]
    density = float(floor.max()) * scale / math.sqrt(rate / 2)
    if bound is not None and density > bound:
        return _Verdict(None, floor, refuse=True, problem=(
            f"the board may never have been still: even the quietest {params.window_s:g} s of the {label} "
            f"show {density:.0f} {unit}, more than the {bound:g} {unit} of a resting MEMS part"))
    still = ok & (std <= params.std_factor * floor).all(axis=1)
    if name == "gyro" and still.any():
        offset = local_offset(mean, still, w, max(9 * w, int(round(params.offset_window_s * rate))))
        still &= (np.abs(mean - offset) <= params.rate_factor * floor).all(axis=1)
    # A row between two readings of a slower sensor takes the verdict of the reading before it.
    pos = np.clip(np.searchsorted(idx, np.arange(len(t)), side="right") - 1, 0, len(idx) - 1)
    return _Verdict(still[pos], floor)


def window_samples(rate_hz: float, params: StillParams = StillParams()) -> int:
    """Samples per stillness window at `rate_hz`: `window_s` of them, but at least `window_samples` (and 3)."""
    return max(3, int(params.window_samples), int(round(params.window_s * rate_hz)))


def local_offset(mean: np.ndarray, still: np.ndarray, w: int, span: int) -> np.ndarray:
    """Per row, the median of the window means `mean` (N×k) of the `still` rows within ±`span`/2 rows.

    Computed on means half a window apart (neighbouring rows share almost all their samples) and held
    in between; a row with no still window within reach takes the overall median."""
    from numpy.lib.stride_tricks import sliding_window_view

    n, k = mean.shape
    step = max(1, w // 2)
    picks = np.arange(0, n, step)
    m = np.where(still[picks, None], mean[picks], np.nan)
    reach = max(1, span // (2 * step))
    pad = np.full((reach, k), np.nan)
    windows = sliding_window_view(np.concatenate([pad, m, pad]), 2 * reach + 1, axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN neighbourhoods: filled below
        local = np.nanmedian(windows, axis=-1)
    local = np.where(np.isfinite(local), local, np.median(mean[still], axis=0))
    return local[np.minimum(np.arange(n) // step, len(picks) - 1)]


def _split_at_gaps(a: int, b: int, gap_after: np.ndarray) -> list[tuple[int, int]]:
    cuts = (np.flatnonzero(gap_after[a:b - 1]) + a + 1).tolist()
    edges = [a, *cuts, b]
    return list(zip(edges[:-1], edges[1:]))


def still_span(t_s, accel_g=None, gyro_dps=None, params: StillParams = StillParams(), mag_ut=None) -> StillSpan:
    """The longest still span of a recording: t_s (N, s, NaN where unknown), accel_g, gyro_dps and mag_ut
    (N×3 or None, NaN where a sample has no reading). The magnetometer is judged only in a record with
    neither gyroscope nor accelerometer readings (where they can tell, a magnetic disturbance is no move).

    Never raises on bad data; an empty, untimed or all-moving record gives a `reason`.
    """
    t_all = np.asarray(t_s, dtype=float).reshape(-1)
    n = len(t_all)
    timed = np.isfinite(t_all)
    if n == 0:
        return StillSpan(None, None, reason="no samples")
    if timed.sum() < 2:
        return StillSpan(None, None, reason="no board timestamps, so the still span cannot be placed in time "
                                            "(give the sample rate)")
    orig = np.flatnonzero(timed)
    t = t_all[timed]
    rec0, rec1 = float(t.min()), float(t.max())
    notes: list[str] = []
    if len(orig) < n:
        notes.append(f"{n - len(orig)} of {n} samples have no board timestamp and are left out")

    def whole(note: str) -> StillSpan:
        return StillSpan(rec0, rec1, rec0, rec1, int(orig[0]), int(orig[-1]) + 1, notes=(*notes, note))

    sensors = []
    for name, values in (("gyro", gyro_dps), ("accel", accel_g), ("mag", mag_ut)):
        if values is None or (name == "mag" and sensors):
            continue
        v = np.asarray(values, dtype=float)
        if v.ndim != 2 or v.shape != (n, 3):
            notes.append(f"{name}: not an N×3 array matching the timestamps; not used to judge stillness")
            continue
        if np.isfinite(v[timed]).all(axis=1).any():
            sensors.append((name, v[timed]))
    if not sensors:
        return whole("no gyroscope or accelerometer readings (nor magnetometer ones), so whether the board "
                     "moved cannot be told: the whole record is evaluated")
    still = np.ones(len(t), dtype=bool)
    judged: list[str] = []
    floors: dict[str, tuple[float, ...]] = {}
    for name, values in sensors:
        verdict = _judge(name, t, values, params)
        if verdict.refuse:
            return StillSpan(None, None, rec0, rec1, notes=tuple(notes), reason=verdict.problem)
        if verdict.still is None:
            notes.append(verdict.problem or f"{name}: stillness not judged")
            continue
        still &= verdict.still
        judged.append(name)
        floors[name] = tuple(float(f) for f in verdict.floor)
    if not judged:
        return whole("the record is too short to judge whether the board moved: the whole record is evaluated")

    moved = tuple((float(t[a]), float(t[b - 1])) for a, b in runs(~still))
    gap_after = np.diff(t) > params.max_gap_s
    rate = _rate_hz(t)
    trim = int(round(params.trim_s * rate)) if rate is not None else 0
    best: tuple[float, int, int] | None = None
    for a0, b0 in runs(still):
        for a, b in _split_at_gaps(a0, b0, gap_after):
            a2 = a + (trim if a > 0 else 0)
            b2 = b - (trim if b < len(t) else 0)
            if b2 - a2 < 2:
                continue
            seg = t[a2:b2]
            duration = float(seg.max() - seg.min())
            if best is None or duration > best[0]:
                best = (duration, a2, b2)
    common = dict(record_start_s=rec0, record_end_s=rec1, moved_s=moved, judged_by=tuple(judged),
                  floors=floors)
    if best is None:
        return StillSpan(None, None, notes=tuple(notes), **common,
                         reason="the board never lay still: no still stretch was found")
    duration, a, b = best
    span = StillSpan(float(t[a:b].min()), float(t[a:b].max()), start_index=int(orig[a]),
                     stop_index=int(orig[b - 1]) + 1, notes=tuple(notes), **common)
    if moved and (duration < params.min_span_s or b - a < MIN_SPAN_SAMPLES):
        return replace(span, reason=(f"the board moved ({span.moves_text()}) and was never still for "
                                     f"{params.reliable_span_s:g} s: the longest still span is {span.start_s:.1f}–"
                                     f"{span.end_s:.1f} s ({duration:.1f} s), too short to evaluate noise (even "
                                     f"its standard deviation needs {params.min_span_s:g} s and "
                                     f"{MIN_SPAN_SAMPLES} samples)"))
    return span
