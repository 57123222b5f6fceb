"""The gyro zero-rate offset, averaged while the board is still, and the Kalman filters' estimate beside it.

Convention: `gyro_cal = gyro_raw − offset_dps` (board axes, deg/s).

Stillness is the accelerometer and gyro std over a window (`PoseParams`), plus the accelerometer's
direction staying put over the whole average (a slow turn about a horizontal axis). A slow, steady turn
about the vertical is invisible to the accelerometer and looks exactly like an offset: keep the board
on a table while it averages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from studio.calibration.poses import PoseParams, StillnessDetector, detect_poses_in_samples
from studio.samples import Orientation, Sample, Vec3

CONVENTION = "gyro_cal = gyro_raw - offset_dps; board axes, deg/s"


@dataclass(frozen=True)
class GyroOffsetParams:
    """When the board counts as still and how long to average."""

    stillness: PoseParams = field(default_factory=lambda: PoseParams(gyro_std_max_dps=0.5))
    """Window and thresholds (default: PoseParams with gyro std at most 0.5 deg/s)."""
    averaging_s: float = 3.0
    """Still time before the first estimate, s (default 3). The estimate then keeps improving for as
    long as the board stays still. Longer: less noise (a 25 mdps/√Hz gyro gives about 0.015 deg/s after
    3 s); shorter: quicker but noisier."""
    max_tilt_change_deg: float = 0.5
    """Largest change of the accelerometer's direction during an average, degrees (default 0.5). A larger
    change is a slow turn, which would bias the offset."""
    max_offset_dps: float = 30.0
    """Offsets beyond this on any axis are rejected as implausible, deg/s (default 30; parts are ±3 typical)."""


@dataclass(frozen=True)
class GyroOffset:
    """A gyro zero-rate offset measured at rest."""

    offset_dps: Vec3
    std_dps: Vec3
    """Per-axis sample standard deviation during the average (the gyro's noise)."""
    n_samples: int
    duration_s: float
    t_s: float | None = None
    """Board time at the end of the average."""

    @property
    def uncertainty_dps(self) -> Vec3:
        """Standard error of the offset, assuming white noise: std/√n."""
        k = 1.0 / math.sqrt(max(1, self.n_samples))
        return (self.std_dps[0] * k, self.std_dps[1] * k, self.std_dps[2] * k)

    def apply(self, gyro_dps: Sequence[float]) -> Vec3:
        return (gyro_dps[0] - self.offset_dps[0], gyro_dps[1] - self.offset_dps[1], gyro_dps[2] - self.offset_dps[2])

    def to_json(self) -> dict[str, Any]:
        return {
            "convention": CONVENTION,
            "offset_dps": list(self.offset_dps),
            "std_dps": list(self.std_dps),
            "n_samples": self.n_samples,
            "duration_s": self.duration_s,
            "t_s": self.t_s,
        }

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> GyroOffset:
        """The inverse of `to_json`; ValueError when a field is missing or not finite."""
        try:
            off = tuple(float(v) for v in obj["offset_dps"])
            std = tuple(float(v) for v in obj.get("std_dps", (0.0, 0.0, 0.0)))
            if len(off) != 3 or len(std) != 3 or not all(math.isfinite(v) for v in off + std):
                raise ValueError("offset_dps and std_dps must be 3 finite numbers")
            t = obj.get("t_s")
            return cls(off, std, int(obj.get("n_samples", 0)), float(obj.get("duration_s", 0.0)),  # type: ignore[arg-type]
                       None if t is None else float(t))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"not a gyro offset: {exc}") from None


@dataclass(frozen=True)
class GyroOffsetResult:
    """An offline estimate: accepted or not, and why."""

    accepted: bool
    offset: GyroOffset | None
    reasons: tuple[str, ...] = ()


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


class GyroOffsetEstimator:
    """Sample-by-sample gyro offset: averages while still, returns a new estimate as it improves.

    `add(sample)` returns a `GyroOffset` when a new estimate is ready (first after `averaging_s` of
    stillness, then once per `averaging_s` while the board stays still), else None. Motion restarts the
    average; the last estimate stays in `latest`.
    """

    def __init__(self, params: GyroOffsetParams = GyroOffsetParams()):
        self.params = params
        self._still = StillnessDetector(params.stillness)
        self.latest: GyroOffset | None = None
        self.reason = "collecting"
        """Why there is no (new) estimate: '' while a clean average runs."""
        self._clear()

    def reset(self) -> None:
        self._still.reset()
        self.latest = None
        self.reason = "collecting"
        self._clear()

    def _clear(self) -> None:
        self._sum = np.zeros(3)
        self._sum2 = np.zeros(3)
        self._n = 0
        self._t0: float | None = None
        self._t_last: float | None = None
        self._next_emit_s = self.params.averaging_s
        self._a_ref: np.ndarray | None = None

    @property
    def progress(self) -> float:
        """Fraction of `averaging_s` averaged so far in the current still run (0-1)."""
        if self._t0 is None or self._t_last is None:
            return 0.0
        return max(0.0, min(1.0, (self._t_last - self._t0) / self.params.averaging_s))

    def add(self, sample: Sample) -> GyroOffset | None:
        st = self._still.add(sample)
        g = sample.gyro_dps
        if g is None or not all(math.isfinite(c) for c in g):
            return None  # accelerometer-only samples between gyro samples: nothing to average
        if not st.still or st.accel_mean_g is None:
            self.reason = st.reason or "moving"
            self._clear()
            return None
        a = np.asarray(st.accel_mean_g)
        if self._a_ref is None:
            self._a_ref = a
        elif _angle_deg(a, self._a_ref) > self.params.max_tilt_change_deg:
            self.reason = (f"turning slowly: the accelerometer direction changed by more than "
                           f"{self.params.max_tilt_change_deg:g} deg")
            self._clear()
            self._a_ref = a
            return None
        t = sample.t_s if sample.t_s is not None and math.isfinite(sample.t_s) else (
            (self._t_last or 0.0) + 1.0 / self.params.stillness.rate_hz)
        if self._t0 is None:
            self._t0 = t
            self.reason = ""
        self._t_last = t
        gv = np.asarray(g, dtype=float)
        self._sum += gv
        self._sum2 += gv * gv
        self._n += 1
        if t - self._t0 >= self._next_emit_s and self._n >= 2:
            self._next_emit_s += self.params.averaging_s
            mean = self._sum / self._n
            std = np.sqrt(np.maximum(self._sum2 / self._n - mean * mean, 0.0))
            if np.abs(mean).max() > self.params.max_offset_dps:
                self.reason = f"offset {np.abs(mean).max():.1f} deg/s exceeds {self.params.max_offset_dps:g} deg/s"
                return None
            self.latest = GyroOffset(tuple(float(v) for v in mean), tuple(float(v) for v in std),  # type: ignore[arg-type]
                                     self._n, float(t - self._t0), float(t))
            return self.latest
        return None


def estimate_gyro_offset(samples: list[Sample], params: GyroOffsetParams = GyroOffsetParams()) -> GyroOffsetResult:
    """The offset from a whole recording: the gyro mean over every static pose, weighted by its length.

    The offset is the same in every pose, so a multi-position recording gives it for free. Rejected
    (with reasons) when the gyro is missing, the board never stays still for `averaging_s` in all, or
    the result is implausible.
    """
    if not any(s.gyro_dps is not None for s in samples):
        return GyroOffsetResult(False, None, ("no gyro readings in the input",))
    det = detect_poses_in_samples(samples, params.stillness)
    poses = [p for p in det.poses if p.gyro_mean_dps is not None and p.gyro_std_dps is not None]
    total_s = sum(p.duration_s for p in poses)
    reasons = []
    if not poses or total_s < params.averaging_s:
        reasons.append(
            f"the board was still for {total_s:.1f} s in all; at least {params.averaging_s:g} s are needed"
        )
        reasons.extend(det.notes())
        return GyroOffsetResult(False, None, tuple(reasons))
    n = np.array([p.n_samples for p in poses], dtype=float)
    means = np.array([p.gyro_mean_dps for p in poses])
    stds = np.array([p.gyro_std_dps for p in poses])
    mean = (means * n[:, None]).sum(axis=0) / n.sum()
    # Pooled within-pose variance: the noise, not the spread of the pose means.
    std = np.sqrt((stds ** 2 * n[:, None]).sum(axis=0) / n.sum())
    spread = means.std(axis=0).max() if len(poses) > 1 else 0.0
    off = GyroOffset(tuple(float(v) for v in mean), tuple(float(v) for v in std), int(n.sum()), float(total_s),  # type: ignore[arg-type]
                     float(poses[-1].end_s))
    accepted = True
    if np.abs(mean).max() > params.max_offset_dps:
        accepted = False
        reasons.append(f"offset {np.abs(mean).max():.1f} deg/s exceeds {params.max_offset_dps:g} deg/s")
    if spread > max(0.2, 5 * std.max() / math.sqrt(max(1.0, n.min()))):
        reasons.append(f"the offset differs between poses by {spread:.2f} deg/s rms (temperature drift, or slow turns)")
    return GyroOffsetResult(accepted, off, tuple(reasons))


def kalman_gyro_offset_dps(orientation: Orientation | None) -> Vec3 | None:
    """The run-time gyro offset an estimator reports (`Orientation.gyro_offset_dps`), as 3 finite floats;
    None when it has none or it is not 3 finite numbers."""
    if orientation is None:
        return None
    v = orientation.gyro_offset_dps
    try:
        if v is None or len(v) != 3:
            return None
        out = (float(v[0]), float(v[1]), float(v[2]))
    except (TypeError, ValueError):
        return None
    return out if all(math.isfinite(c) for c in out) else None


def offset_difference_dps(measured: GyroOffset | None, kalman_dps: Vec3 | None) -> Vec3 | None:
    """Kalman estimate minus the at-rest measurement, per axis (None when either is missing)."""
    if measured is None or kalman_dps is None:
        return None
    return tuple(k - m for k, m in zip(kalman_dps, measured.offset_dps))  # type: ignore[return-value]


STORE_SECTION = "gyro"


def save_gyro(board_key: str, offset: GyroOffset, store_dir=None):
    """Stores `offset` in the board's calibration file (section "gyro"); returns the file's path."""
    from studio.calibration.store import save_section

    value = offset.to_json()
    value["units"] = {"offset_dps": "deg/s", "std_dps": "deg/s", "duration_s": "s"}
    return save_section(board_key, STORE_SECTION, value, store_dir)


def load_gyro(board_key: str, store_dir=None) -> tuple[GyroOffset | None, str | None]:
    """(the stored gyro offset, error): (None, None) when none is stored."""
    from studio.calibration.store import board_file, load_section

    obj, err = load_section(board_key, STORE_SECTION, store_dir)
    if obj is None:
        return None, err
    try:
        return GyroOffset.from_json(obj), None
    except ValueError as exc:
        return None, f"{board_file(board_key, store_dir)}: {exc}"
