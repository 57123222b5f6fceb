"""Finding the static poses in an accelerometer (and gyro) recording, and averaging each one.

A multi-position accelerometer calibration needs the mean specific force of the board in each
pose it was put down in. `detect_poses` finds those poses in a whole recording (free-form
workflow); `StillnessDetector` answers "is the board still right now?" sample by sample (the
guided workflow and the gyro offset use it).

Stillness is judged over a sliding window: the board is still when, over the last `window_s`,
the standard deviation of every accelerometer axis is at most `accel_std_max_g` and (when a gyro is
present) every gyro axis's standard deviation is at most `gyro_std_max_dps` and its mean is within
`gyro_rate_max_dps` of the gyro's rest offset. A run of still samples becomes a pose when it lasts
at least `min_pose_s` after trimming `trim_s` at each end, does not drift (first half against second
half) by more than `drift_max_g`, and no axis sits on a clipped (saturated) value.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from studio.analysis.windows import moving_stats, runs
from studio.samples import Sample, Vec3


@dataclass(frozen=True)
class PoseParams:
    """Thresholds for stillness and poses. Units are in the names; defaults suit a MEMS IMU at 25-400 Hz."""

    window_s: float = 0.4
    """Sliding window for the stillness statistics, s (default 0.4), centred on each sample, so a
    pose loses half a window at each end. Longer: steadier decisions, but
    short poses and pose edges are lost; shorter: noise and slow motion slip through."""
    accel_std_max_g: float = 0.008
    """Largest per-axis accelerometer standard deviation over the window that still counts as still,
    g (default 0.008 = 8 mg, about 6x the noise of a 1.3 mg rms part). Raise it for noisy parts or a
    vibrating bench; lower it to reject gentle handling."""
    gyro_std_max_dps: float = 1.0
    """Largest per-axis gyro standard deviation over the window, deg/s (default 1.0). Ignored without a
    gyro. Raise for noisy gyros; lower to catch tremor."""
    gyro_rate_max_dps: float = 2.0
    """Largest |window-mean gyro - rest offset| per axis, deg/s (default 2.0). Catches slow, steady
    turns the accelerometer std cannot see. The rest offset is the median over the accelerometer-still
    windows. Lower it to reject slower turns; raise it if the gyro offset wanders."""
    min_pose_s: float = 0.5
    """Shortest pose kept, s, after trimming (default 0.5). Longer: better means, fewer poses."""
    trim_s: float = 0.05
    """Dropped from each end of a still run, s (default 0.05), on top of the half window, so the settling after a move and the
    start of the next move stay out of the average."""
    drift_max_g: float = 0.003
    """Largest difference between the means of the first and second half of a pose, g (default 0.003).
    A pose that drifts more was a slow move, not a pose. Lower it for precision work."""
    saturation_g: float | None = None
    """Full-scale of the accelerometer, g (default None: detect clipping from the data, i.e. an axis
    sitting on the recording's extreme value for more than half of a pose). Poses reaching it are
    excluded."""
    rate_hz: float = 100.0
    """Sample rate assumed when samples carry no time, Hz (default 100)."""


@dataclass(frozen=True)
class StaticPose:
    """One static pose: where it is in the recording and its averaged readings."""

    index: int
    start_s: float
    end_s: float
    n_samples: int
    mean_g: Vec3
    """Mean specific force over the pose (the units of the input; g for the studio)."""
    std_g: Vec3
    """Per-axis standard deviation of the samples in the pose."""
    gyro_mean_dps: Vec3 | None = None
    gyro_std_dps: Vec3 | None = None
    saturated: bool = False
    """An axis reached the accelerometer's full scale: the mean is biased, the pose must not be fitted."""

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


@dataclass(frozen=True)
class RejectedRun:
    """A still run that did not become a pose, and why (plain language)."""

    start_s: float
    end_s: float
    reason: str


@dataclass(frozen=True)
class PoseDetection:
    """All the poses found in a recording, the still runs rejected, and counts of unusable samples."""

    poses: tuple[StaticPose, ...]
    rejected: tuple[RejectedRun, ...] = ()
    n_samples: int = 0
    n_bad_samples: int = 0
    """Samples without a finite accelerometer reading (skipped)."""
    rate_hz: float = 0.0
    short_runs: int = 0
    """Still runs shorter than `min_pose_s`: the board moved during what may have been meant as a pose."""

    def notes(self) -> list[str]:
        """Plain-language notes about what was skipped, for a calibration's reasons."""
        out = []
        if self.n_bad_samples:
            out.append(f"{self.n_bad_samples} of {self.n_samples} samples had no finite accelerometer reading")
        if self.short_runs:
            out.append(
                f"{self.short_runs} still period(s) were too short to be poses: the board moved during them"
            )
        for r in self.rejected:
            out.append(f"pose at {r.start_s:.1f}-{r.end_s:.1f} s not used: {r.reason}")
        for p in self.poses:
            if p.saturated:
                out.append(f"pose at {p.start_s:.1f}-{p.end_s:.1f} s not used: an axis is saturated (clipped)")
        return out


def _arrays(samples: list[Sample]) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    accel = np.array(
        [s.accel_g if s.accel_g is not None else (math.nan,) * 3 for s in samples], dtype=float
    ).reshape(-1, 3)
    has_gyro = any(s.gyro_dps is not None for s in samples)
    gyro = (
        np.array([s.gyro_dps if s.gyro_dps is not None else (math.nan,) * 3 for s in samples], dtype=float).reshape(-1, 3)
        if has_gyro else None
    )
    has_t = bool(samples) and all(s.t_s is not None and math.isfinite(s.t_s) for s in samples)
    t = np.array([s.t_s for s in samples], dtype=float) if has_t else None
    return accel, gyro, t


def detect_poses_in_samples(samples: list[Sample], params: PoseParams = PoseParams()) -> PoseDetection:
    """`detect_poses` over studio Samples (accelerometer in g, gyro in deg/s)."""
    accel, gyro, t = _arrays(samples)
    return detect_poses(accel, gyro_dps=gyro, t_s=t, params=params)


def _rate_hz(t_s: np.ndarray | None, default_hz: float) -> float:
    if t_s is None or len(t_s) < 2:
        return default_hz
    dt = np.diff(t_s)
    dt = dt[np.isfinite(dt) & (dt > 0)]
    if len(dt) == 0:
        return default_hz
    return float(1.0 / np.median(dt))


def _clip_values(accel: np.ndarray, params: PoseParams) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis (low, high) clip levels; ±inf where the axis does not look clipped."""
    if params.saturation_g is not None:
        fs = float(params.saturation_g)
        return np.full(3, -fs), np.full(3, fs)
    finite = np.isfinite(accel).all(axis=1)
    a = accel[finite]
    if len(a) == 0:
        return np.full(3, -np.inf), np.full(3, np.inf)
    return a.min(axis=0), a.max(axis=0)


def _looks_clipped(seg: np.ndarray, lo_clip: np.ndarray, hi_clip: np.ndarray) -> bool:
    """True when an axis sits on the recording's extreme value (beyond 0.5 g) for most of the pose.

    Noise alone reaches a recording's extreme only in its tail; a clipped axis sits on it. A part so
    coarsely quantised that no axis shows any noise is not judged (set `saturation_g` for it).
    """
    std = seg.std(axis=0)
    for k in range(3):
        others_noisy = bool((np.delete(std, k) > 0).any())
        for rail, side in ((hi_clip[k], seg[:, k] >= hi_clip[k]), (lo_clip[k], seg[:, k] <= lo_clip[k])):
            if abs(rail) >= 0.5 and side.mean() > 0.5 and others_noisy:
                return True
    return False


def detect_poses(
    accel_g: np.ndarray,
    gyro_dps: np.ndarray | None = None,
    t_s: np.ndarray | None = None,
    params: PoseParams = PoseParams(),
) -> PoseDetection:
    """The static poses in a recording: accel_g (N×3), optional gyro_dps (N×3, NaN where missing) and t_s (N).

    Never raises on bad data: NaN rows are skipped and counted; an empty or all-moving recording gives
    no poses (and the reasons say why).
    """
    accel = np.asarray(accel_g, dtype=float).reshape(-1, 3)
    n = len(accel)
    finite = np.isfinite(accel).all(axis=1)
    n_bad = int(n - finite.sum())
    rate = _rate_hz(t_s, params.rate_hz)
    if t_s is None or len(t_s) != n:
        t = np.arange(n) / rate
    else:
        t = np.asarray(t_s, dtype=float)
    if n == 0 or finite.sum() < 2:
        return PoseDetection((), (), n, n_bad, rate)
    w = max(3, int(round(params.window_s * rate)))
    _, a_std = moving_stats(accel, w)
    still = np.nan_to_num(a_std, nan=np.inf).max(axis=1) <= params.accel_std_max_g

    gyro = None
    if gyro_dps is not None:
        gyro = np.asarray(gyro_dps, dtype=float).reshape(-1, 3)
        if len(gyro) != n or not np.isfinite(gyro).all(axis=1).any():
            gyro = None
    if gyro is not None:
        g_mean, g_std = moving_stats(gyro, w)
        g_ok = np.isfinite(g_std).all(axis=1)
        quiet = g_ok & still & (g_std.max(axis=1, initial=0, where=np.isfinite(g_std)) <= params.gyro_std_max_dps)
        offset = np.median(g_mean[quiet], axis=0) if quiet.any() else np.zeros(3)
        g_still = g_ok & (g_std <= params.gyro_std_max_dps).all(axis=1) & (
            np.abs(g_mean - offset) <= params.gyro_rate_max_dps
        ).all(axis=1)
        # Samples with no gyro reading (slower gyro) are judged on the accelerometer alone.
        still &= g_still | ~g_ok

    lo_clip, hi_clip = _clip_values(accel, params)
    trim = int(round(params.trim_s * rate))
    min_len = max(2, int(round(params.min_pose_s * rate)))
    poses: list[StaticPose] = []
    rejected: list[RejectedRun] = []
    short = 0
    for a, b in runs(still):
        a2, b2 = a + trim, b - trim
        if b2 - a2 < min_len:
            short += 1
            continue
        seg = accel[a2:b2]
        seg = seg[np.isfinite(seg).all(axis=1)]
        if len(seg) < min_len:
            short += 1
            continue
        half = len(seg) // 2
        drift = np.abs(seg[:half].mean(axis=0) - seg[half:].mean(axis=0)).max()
        if drift > params.drift_max_g:
            rejected.append(RejectedRun(float(t[a2]), float(t[b2 - 1]),
                                        f"it drifted by {drift * 1000:.1f} mg (limit {params.drift_max_g * 1000:.1f} mg): a slow move"))
            continue
        if params.saturation_g is not None:
            sat = bool((np.abs(seg) >= params.saturation_g).any())
        else:
            sat = _looks_clipped(seg, lo_clip, hi_clip)
        gm = gs = None
        if gyro is not None:
            gseg = gyro[a2:b2]
            gseg = gseg[np.isfinite(gseg).all(axis=1)]
            if len(gseg):
                gm = tuple(float(v) for v in gseg.mean(axis=0))
                gs = tuple(float(v) for v in gseg.std(axis=0))
        poses.append(StaticPose(
            index=len(poses),
            start_s=float(t[a2]),
            end_s=float(t[b2 - 1]),
            n_samples=int(len(seg)),
            mean_g=tuple(float(v) for v in seg.mean(axis=0)),  # type: ignore[arg-type]
            std_g=tuple(float(v) for v in seg.std(axis=0)),  # type: ignore[arg-type]
            gyro_mean_dps=gm,  # type: ignore[arg-type]
            gyro_std_dps=gs,  # type: ignore[arg-type]
            saturated=sat,
        ))
    return PoseDetection(tuple(poses), tuple(rejected), n, n_bad, rate, short)


@dataclass(frozen=True)
class Stillness:
    """The stillness verdict for the latest window."""

    still: bool
    accel_std_g: float
    """Largest per-axis accelerometer std over the window (NaN until the window is full)."""
    gyro_std_dps: float | None
    accel_mean_g: Vec3 | None
    reason: str = ""
    """Why the board is not still, in plain language ('' when still)."""


@dataclass
class StillnessDetector:
    """Sample-by-sample stillness over the last `params.window_s` (no clocks: it uses the samples' t_s).

    Only gyro std is used here (not the rate against an offset: the offset is what the gyro estimator is
    looking for).
    """

    params: PoseParams = field(default_factory=PoseParams)
    _accel: deque = field(default_factory=deque, repr=False)
    _gyro: deque = field(default_factory=deque, repr=False)
    _t: deque = field(default_factory=deque, repr=False)
    _n: int = 0

    def reset(self) -> None:
        self._accel.clear()
        self._gyro.clear()
        self._t.clear()
        self._n = 0

    def add(self, sample: Sample) -> Stillness:
        """Adds one sample; samples without a finite accelerometer reading reset the window."""
        a = sample.accel_g
        if a is None or not all(math.isfinite(c) for c in a):
            self.reset()
            return Stillness(False, math.nan, None, None, "no accelerometer reading")
        t = sample.t_s if sample.t_s is not None and math.isfinite(sample.t_s) else self._n / self.params.rate_hz
        self._n += 1
        if self._t and t < self._t[-1]:
            self.reset()  # time went backwards: a new stream
        self._t.append(t)
        self._accel.append(a)
        g = sample.gyro_dps
        self._gyro.append(g if g is not None and all(math.isfinite(c) for c in g) else None)
        while self._t and self._t[-1] - self._t[0] > self.params.window_s:
            self._t.popleft()
            self._accel.popleft()
            self._gyro.popleft()
        span = self._t[-1] - self._t[0]
        if len(self._t) < 3 or span < 0.8 * self.params.window_s:
            return Stillness(False, math.nan, None, None, "collecting")
        acc = np.array(self._accel)
        a_std = float(acc.std(axis=0).max())
        mean = tuple(float(v) for v in acc.mean(axis=0))
        gyros = [v for v in self._gyro if v is not None]
        g_std = float(np.array(gyros).std(axis=0).max()) if len(gyros) >= 3 else None
        if a_std > self.params.accel_std_max_g:
            return Stillness(False, a_std, g_std, mean,  # type: ignore[arg-type]
                             f"moving: accelerometer std {a_std * 1000:.1f} mg > {self.params.accel_std_max_g * 1000:.1f} mg")
        if g_std is not None and g_std > self.params.gyro_std_max_dps:
            return Stillness(False, a_std, g_std, mean,  # type: ignore[arg-type]
                             f"turning: gyro std {g_std:.2f} deg/s > {self.params.gyro_std_max_dps:.2f} deg/s")
        return Stillness(True, a_std, g_std, mean)  # type: ignore[arg-type]
