"""Precision accelerometer calibration: fitting the static poses to the 1 g sphere (NXP's 4/7/10-element models).

The model (NXP V7 `precisionAccelerometer.c`, and DESIGN.md): under zero acceleration a distorted
accelerometer measures `W·R·g + V`, where W holds gain, cross-axis coupling and package rotation and V
the offsets. The calibration is applied as

    accel_cal = R0ᵀ · invW · (accel_raw − V)

- V (`offset_g`, g) and a symmetric invW (`gain_inv`) are fitted so that every pose lands on the 1 g
  sphere. A sphere fit can only identify the symmetric part of W⁻¹ (its polar factor): a rotation of the
  package leaves every |reading| unchanged.
- R0 (`flat_rotation`) is the "flat" reference: the shortest-arc rotation taking +z to the calibrated
  reading of the flat pose, so that the board reads exactly flat (0, 0, 1 g) in that pose. Rotation about
  the vertical is not observable from an accelerometer and stays untouched.

Models: 4 elements (V + one common gain), 7 (V + a gain per axis), 10 (V + full symmetric invW). As in
NXP, the count of poses sets the highest model (≥ 9 → 10, ≥ 6 → 7, ≥ 4 → 4); here the spread of the
poses may then lower it: a model whose parameters the poses do not pin down is stepped down (see
`AccelFitParams.max_dilution`). Each fit starts from NXP's algebraic solution (normal equations for 4,
smallest eigenvector for 7 and 10) and is refined by Gauss-Newton on the geometric residual
|invW·(x − V)| − 1 g, which is the figure reported.

The sphere fit itself (the models' algebra and the Gauss-Newton refinement) is in `accel_sphere.py`;
this module chooses the model, judges the fit, adds R0 and stores the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from studio.calibration.accel_sphere import (MIN_POSES, MODELS, SphereFit, dilution, fit_sphere,  # noqa: F401
                                             polar_symmetric, sym_sqrt)
from studio.calibration.poses import PoseDetection, PoseParams, StaticPose, detect_poses_in_samples
from studio.rotations import quat_to_matrix, shortest_arc
from studio.samples import Sample, Vec3

CONVENTION = (
    "accel_cal = R0^T * invW * (accel_raw - V); V = offset_g (g), invW = gain_inv (symmetric, "
    "fitted to the 1 g sphere), R0 = flat_rotation (identity when null); all in board axes"
)
STANDARD_GRAVITY_MPS2 = 9.80665
_AXES = "XYZ"
_Z_UP: Vec3 = (0.0, 0.0, 1.0)

Mat3 = tuple[Vec3, Vec3, Vec3]


def _mat3(m: Any) -> Mat3:
    a = np.asarray(m, dtype=float).reshape(3, 3)
    return tuple(tuple(float(v) for v in row) for row in a)  # type: ignore[return-value]


def _vec3(v: Any) -> Vec3:
    a = np.asarray(v, dtype=float).reshape(3)
    return (float(a[0]), float(a[1]), float(a[2]))


_IDENTITY: Mat3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class AccelCalibration:
    """A precision accelerometer calibration, applied as accel_cal = R0ᵀ · invW · (accel_raw − V)."""

    model: int = 0
    """4, 7 or 10 elements; 0 for the identity (no calibration)."""
    offset_g: Vec3 = (0.0, 0.0, 0.0)
    """V: the offsets after mount, g."""
    gain_inv: Mat3 = _IDENTITY
    """invW: symmetric inverse gain, scaled so that calibrated poses lie on the 1 g sphere."""
    flat_rotation: Mat3 | None = None
    """R0: the flat-reference rotation (None: no flat reference, R0 = I)."""

    @classmethod
    def identity(cls) -> AccelCalibration:
        return cls()

    def matrix(self) -> np.ndarray:
        """R0ᵀ · invW as a 3×3 array."""
        m = np.array(self.gain_inv, dtype=float)
        if self.flat_rotation is not None:
            m = np.array(self.flat_rotation, dtype=float).T @ m
        return m

    def apply(self, accel_g: Sequence[float]) -> Vec3:
        """The calibrated specific force for one raw reading (g)."""
        return _vec3(self.matrix() @ (np.asarray(accel_g, dtype=float) - np.asarray(self.offset_g)))

    def apply_array(self, accel_g: np.ndarray) -> np.ndarray:
        """Calibrated readings for an N×3 array of raw readings (g)."""
        a = np.asarray(accel_g, dtype=float).reshape(-1, 3)
        return (a - np.asarray(self.offset_g)) @ self.matrix().T

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict for the per-board calibration file (the convention is stored with it)."""
        return {
            "convention": CONVENTION,
            "model": self.model,
            "offset_g": list(self.offset_g),
            "gain_inv": [list(r) for r in self.gain_inv],
            "flat_rotation": None if self.flat_rotation is None else [list(r) for r in self.flat_rotation],
        }

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> AccelCalibration:
        """The inverse of `to_json`; ValueError when a field is missing or not finite."""
        try:
            cal = cls(
                model=int(obj.get("model", 0)),
                offset_g=_vec3(obj["offset_g"]),
                gain_inv=_mat3(obj["gain_inv"]),
                flat_rotation=None if obj.get("flat_rotation") is None else _mat3(obj["flat_rotation"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"not an accelerometer calibration: {exc}") from None
        values = list(cal.offset_g) + [v for r in cal.gain_inv for v in r]
        if cal.flat_rotation is not None:
            values += [v for r in cal.flat_rotation for v in r]
        if not all(math.isfinite(v) for v in values):
            raise ValueError("not an accelerometer calibration: non-finite values")
        return cal


@dataclass(frozen=True)
class AccelFitParams:
    """How the model is chosen and when a fit is accepted."""

    model: int | str = "auto"
    """4, 7, 10 or "auto" (default): auto takes the highest model the pose count allows (NXP: ≥ 9 → 10,
    ≥ 6 → 7, ≥ 4 → 4) and steps down while the poses do not pin it down. A fixed model is rejected rather
    than stepped down."""
    max_dilution: float = 10.0
    """Largest allowed error amplification, mg of parameter error per mg of pose error (default 10),
    from the geometry of the poses alone (the fit's Jacobian). Six faces give about 0.7; poses bunched in
    one cap give hundreds. Lower it to demand better-spread poses; raise it to accept poorer ones."""
    min_plane_thickness: float = 0.005
    """Smallest eigenvalue of the mean of d·dᵀ over the pose directions d (unit vectors), dimensionless
    (default 0.005, about 4° rms out of a plane through the origin). Below it the board was turned about
    one axis only, and the offset and gain along that axis cannot be found: the fit is rejected."""
    max_residual_mg: float = 10.0
    """Largest accepted rms of |calibrated pose| − 1 g over the poses, mg (default 10). Lower it for
    precision work; a larger residual means motion in a pose, a non-linear part or a wrong model."""
    max_offset_g: float = 0.3
    """Largest accepted offset on any axis, g (default 0.3). MEMS parts are within ±0.1 g after mount."""
    gain_range: tuple[float, float] = (0.7, 1.3)
    """Accepted range of the forward gains (1/eigenvalues of invW), dimensionless (default 0.7-1.3)."""
    flat_pose: int | None = 0
    """Index of the flat-reference pose (default 0, as NXP's PA00); None: no R0."""
    max_flat_tilt_deg: float = 30.0
    """The flat pose is used only when its calibrated reading is within this angle of +z (board face up),
    degrees (default 30). Raise it for boards mounted at a steep angle."""
    refine: bool = True
    """Refine the algebraic fit by Gauss-Newton on the geometric residual (default True)."""


@dataclass(frozen=True)
class AccelFit:
    """The result of a calibration attempt: the calibration, whether it is accepted, and why."""

    accepted: bool
    calibration: AccelCalibration
    positions_used: int
    residual_mg: float | None
    """rms over the poses used of (|calibrated pose mean| − 1 g), mg (None when nothing was fitted)."""
    pose_residuals_mg: tuple[float, ...] = ()
    """Per pose used, |calibrated pose mean| − 1 g, mg (signed)."""
    reasons: tuple[str, ...] = ()
    """Plain-language reasons: why rejected, why a lower model, which poses were left out."""
    dilution: float | None = None
    """mg of parameter error per mg of pose error for the chosen model (see AccelFitParams.max_dilution)."""
    pose_indices: tuple[int, ...] = ()
    """Which poses (indices into the detection or the input list) were fitted."""
    residual_loo_mg: float | None = None
    """Leave-one-out: rms over the poses of (|pose mean calibrated by a fit without it| − 1 g), mg. The
    in-sample residual shrinks as parameters are added (10 parameters on 10 poses fit anything); this one
    is the error to expect on a pose the fit has not seen. None with one pose too few to refit."""

    @property
    def model(self) -> int | None:
        return self.calibration.model or None

    def to_json(self) -> dict[str, Any]:
        """The `studio accelcal --json` object (DESIGN.md)."""
        cal = self.calibration
        return {
            "accepted": self.accepted,
            "model": self.model,
            "offset_g": list(cal.offset_g),
            "gain_inv": [list(r) for r in cal.gain_inv],
            "flat_rotation": None if cal.flat_rotation is None else [list(r) for r in cal.flat_rotation],
            "positions_used": self.positions_used,
            "residual_mg": self.residual_mg,
            "reasons": list(self.reasons),
        }


def leave_one_out_mg(points_g: np.ndarray, model: int, refine: bool = True) -> float | None:
    """rms of each pose's |calibrated| − 1 g under the `model` fit of the other poses, mg (None when the
    others are too few for the model, or a refit fails)."""
    pts = np.asarray(points_g, dtype=float).reshape(-1, 3)
    if len(pts) - 1 < MIN_POSES[model]:
        return None
    errors = []
    for i in range(len(pts)):
        try:
            fit = fit_sphere(np.delete(pts, i, axis=0), model, refine=refine)
        except (ValueError, np.linalg.LinAlgError):
            return None
        errors.append(float(np.linalg.norm(fit.gain_inv @ (pts[i] - fit.offset))) - 1.0)
    return float(math.sqrt(np.mean(np.square(errors)))) * 1000.0


def flat_rotation_for(calibrated_flat_g: Sequence[float]) -> np.ndarray:
    """R0 for a calibrated flat-pose reading: R0·(0, 0, 1) is that reading's direction, so R0ᵀ maps it
    onto +z (the shortest arc; upside down, the half turn about board x, R0 = diag(1, −1, −1))."""
    up = tuple(float(c) for c in np.asarray(calibrated_flat_g, dtype=float).reshape(3))
    return np.array(quat_to_matrix(shortest_arc(_Z_UP, up, opposite_axis=(1.0, 0.0, 0.0))))


def _directions(points: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(points, axis=1, keepdims=True)
    return points / np.where(n > 0, n, 1.0)


def _coverage_hints(dirs: np.ndarray) -> list[str]:
    """Which axes were never turned up or down (a hint for the reasons)."""
    hints = []
    for k in range(3):
        missing = []
        if dirs[:, k].max() < 0.5:
            missing.append("up")
        if dirs[:, k].min() > -0.5:
            missing.append("down")
        if missing:
            hints.append(f"no pose had the {_AXES[k]} axis pointing {' or '.join(missing)}")
    return hints


def _reject(n: int, reasons: list[str], indices: Sequence[int] = ()) -> AccelFit:
    return AccelFit(False, AccelCalibration.identity(), n, None, (), tuple(reasons), None, tuple(indices))


def calibrate_poses(
    means_g: np.ndarray | Sequence[Sequence[float]],
    params: AccelFitParams = AccelFitParams(),
    indices: Sequence[int] | None = None,
    notes: Iterable[str] = (),
) -> AccelFit:
    """Chooses a model, fits the pose means (N×3, g), adds R0 from pose `params.flat_pose`, and judges it.

    `indices` names the poses (default 0..N-1); `params.flat_pose` refers to those names. `notes` are
    reasons gathered earlier (e.g. poses excluded by detection). Never raises on bad input.
    """
    reasons = list(notes)
    pts = np.asarray(means_g, dtype=float).reshape(-1, 3)
    idx = list(range(len(pts))) if indices is None else list(indices)
    keep = np.isfinite(pts).all(axis=1)
    if not keep.all():
        reasons.append(f"{int((~keep).sum())} pose(s) with non-finite means left out")
        pts = pts[keep]
        idx = [i for i, k in zip(idx, keep) if k]
    n = len(pts)
    if n < MIN_POSES[4]:
        reasons.append(
            f"too few static poses: {n} found, at least 4 are needed (6 for per-axis gains, 9 for the full model)"
        )
        return _reject(n, reasons, idx)
    dirs = _directions(pts)
    # Second moment about the origin: near zero along an axis no pose ever leans towards, i.e. every
    # pose on one great circle (the board turned about one axis only). Caps are the dilution's job.
    w, q = np.linalg.eigh(dirs.T @ dirs / n)
    if w[0] < params.min_plane_thickness:
        normal = q[:, 0]
        reasons.append(
            "all poses lie in one plane (the board was turned about one axis only, close to board "
            f"[{normal[0]:+.2f}, {normal[1]:+.2f}, {normal[2]:+.2f}]): turn it about a second axis"
        )
        return _reject(n, reasons, idx)

    if params.model == "auto":
        top = 10 if n >= 9 else 7 if n >= 6 else 4
        candidates = [m for m in (10, 7, 4) if m <= top]
    else:
        m = int(params.model)
        if m not in MODELS:
            return _reject(n, reasons + [f"unknown model {params.model!r}: choose 4, 7, 10 or auto"], idx)
        if n < MIN_POSES[m]:
            return _reject(n, reasons + [f"the {m}-element model needs at least {MIN_POSES[m]} poses; {n} found"], idx)
        candidates = [m]
        top = m
    if params.model == "auto" and top < 10:
        reasons.append(f"{n} poses: the {top}-element model (9 poses are needed for the full 10-element model)")

    chosen: SphereFit | None = None
    chosen_dil = None
    for i, m in enumerate(candidates):
        nxt = candidates[i + 1] if i + 1 < len(candidates) else None
        step = f"; trying the {nxt}-element model" if nxt else ""
        try:
            fit = fit_sphere(pts, m, refine=params.refine)
        except (ValueError, np.linalg.LinAlgError) as exc:
            reasons.append(f"{m}-element fit failed ({exc}){step}")
            continue
        dil = dilution(pts, fit)
        if dil > params.max_dilution:
            amp = "an unbounded" if not math.isfinite(dil) else f"a {dil:.0f}x"
            reasons.append(
                f"the poses do not pin down the {m}-element model ({amp} error amplification, limit "
                f"{params.max_dilution:g}x){step}"
            )
            continue
        chosen, chosen_dil = fit, dil
        break
    if chosen is None:
        reasons.extend(_coverage_hints(dirs))
        return _reject(n, reasons, idx)
    if chosen.model < top:
        reasons.extend(_coverage_hints(dirs))
    if n == MIN_POSES[chosen.model]:
        reasons.append(f"{n} poses for {n} parameters: the residual cannot show errors; add poses")

    flat = None
    if params.flat_pose is not None:
        if params.flat_pose in idx:
            k = idx.index(params.flat_pose)
            g0 = chosen.gain_inv @ (pts[k] - chosen.offset)
            tilt = math.degrees(math.acos(float(np.clip(g0[2] / np.linalg.norm(g0), -1, 1))))
            if tilt <= params.max_flat_tilt_deg:
                flat = _mat3(flat_rotation_for(g0))
            else:
                reasons.append(
                    f"pose {params.flat_pose} is {tilt:.0f} deg from flat (limit {params.max_flat_tilt_deg:g}): "
                    "no flat reference"
                )
        else:
            reasons.append(f"pose {params.flat_pose} (the flat reference) was not usable: no flat reference")

    cal = AccelCalibration(chosen.model, _vec3(chosen.offset), _mat3(chosen.gain_inv), flat)
    res_mg = chosen.residuals * 1000.0
    rms = float(math.sqrt(np.mean(res_mg ** 2)))
    accepted = True
    if rms > params.max_residual_mg:
        accepted = False
        worst = int(np.argmax(np.abs(res_mg)))
        reasons.append(
            f"residual {rms:.2f} mg rms exceeds {params.max_residual_mg:g} mg (worst: pose {idx[worst]}, "
            f"{res_mg[worst]:+.1f} mg): motion in a pose, or a model that does not fit"
        )
    if np.abs(chosen.offset).max() > params.max_offset_g:
        accepted = False
        reasons.append(
            f"offset {np.abs(chosen.offset).max() * 1000:.0f} mg exceeds {params.max_offset_g * 1000:.0f} mg: "
            "not a plausible accelerometer offset (wrong units?)"
        )
    gains = 1.0 / np.linalg.eigvalsh(chosen.gain_inv)
    lo, hi = params.gain_range
    if gains.min() < lo or gains.max() > hi:
        accepted = False
        reasons.append(
            f"gains {gains.min():.3f}-{gains.max():.3f} outside {lo:g}-{hi:g}: not a plausible accelerometer "
            "(input not in g?)"
        )
    return AccelFit(accepted, cal, n, rms, tuple(float(v) for v in res_mg), tuple(reasons), chosen_dil, tuple(idx),
                    leave_one_out_mg(pts, chosen.model, params.refine))


def calibrate_detection(detection: PoseDetection, params: AccelFitParams = AccelFitParams()) -> AccelFit:
    """`calibrate_poses` over detected poses, leaving out saturated ones and carrying the detection's notes."""
    used = [p for p in detection.poses if not p.saturated]
    notes = detection.notes()
    if detection.poses and not used:
        notes.append("every pose is saturated: the accelerometer range is too small for 1 g on an axis")
    return calibrate_poses(
        np.array([p.mean_g for p in used], dtype=float).reshape(-1, 3),
        params,
        indices=[p.index for p in used],
        notes=notes,
    )


def calibrate_samples(
    samples: list[Sample],
    pose_params: PoseParams = PoseParams(),
    fit_params: AccelFitParams = AccelFitParams(),
) -> tuple[AccelFit, PoseDetection]:
    """The free-form workflow: detect static poses in `samples` and fit them."""
    detection = detect_poses_in_samples(samples, pose_params)
    return calibrate_detection(detection, fit_params), detection


def pose_means(poses: Iterable[StaticPose]) -> np.ndarray:
    """N×3 array of the poses' mean readings."""
    return np.array([p.mean_g for p in poses], dtype=float).reshape(-1, 3)


# ----------------------------------------------------------------------------------------------
# Export of offsets to the MotionCal/Adafruit calibration packet fields


@dataclass(frozen=True)
class FirmwareOffsets:
    """The accelerometer and gyro offset fields of the 68-byte MotionCal packet, in one firmware's units."""

    firmware: str
    accel_offset_g: Vec3
    """The offsets in studio units (g), as `studio.calibration.export.motioncal_packet` takes them."""
    gyro_offset_dps: Vec3
    """The gyro offsets in studio units (deg/s), as `motioncal_packet` takes them."""
    accel_offsets: Vec3
    """Packet floats [0..2]: g for NXPMotionSense, m/s² for Adafruit_Sensor_Calibration."""
    gyro_offsets: Vec3
    """Packet floats [3..5]: deg/s for NXPMotionSense, rad/s for Adafruit_Sensor_Calibration."""
    accel_unit: str
    gyro_unit: str
    notes: tuple[str, ...] = field(default=())


FIRMWARES = {
    "nxpmotionsense": ("g", "dps"),
    "adafruit": ("m/s^2", "rad/s"),
}
_FIRMWARE_ALIASES = {
    "nxp": "nxpmotionsense", "nxpmotionsense": "nxpmotionsense", "nxp_motion_sense": "nxpmotionsense",
    "adafruit": "adafruit", "adafruit_sensor_calibration": "adafruit", "adafruit_sensor_cal": "adafruit",
}


def firmware_offsets(
    firmware: str,
    accel: AccelCalibration | None = None,
    gyro_offset_dps: Sequence[float] | None = None,
) -> FirmwareOffsets:
    """The offsets to put in the MotionCal/Adafruit packet for `firmware` ("nxpmotionsense" or "adafruit").

    `accel_offsets`/`gyro_offsets` are the packet's values in the firmware's units (to show or to check an
    echo); to build the packet, pass the studio-unit fields `accel_offset_g`/`gyro_offset_dps` to
    `studio.calibration.export.motioncal_packet(..., firmware=...)`, which converts itself. Those firmwares only subtract an accelerometer offset, so invW and R0 are not carried (a note says so
    when they are not the identity). Missing inputs give zeros, as MotionCal sends. ValueError for an
    unknown firmware.
    """
    key = _FIRMWARE_ALIASES.get(firmware.strip().lower().replace("-", "_"))
    if key is None:
        raise ValueError(f"unknown firmware {firmware!r}: choose nxpmotionsense or adafruit")
    a = np.zeros(3) if accel is None else np.asarray(accel.offset_g, dtype=float)
    gy = np.zeros(3) if gyro_offset_dps is None else np.asarray(gyro_offset_dps, dtype=float)
    notes = []
    if accel is not None and (
        not np.allclose(np.array(accel.gain_inv), np.eye(3), atol=1e-6) or accel.flat_rotation is not None
    ):
        notes.append("the packet carries accelerometer offsets only: gains (invW) and R0 are not sent")
    if key == "adafruit":
        a = a * STANDARD_GRAVITY_MPS2
        gy = np.radians(gy)
    au, gu = FIRMWARES[key]
    studio_a = _vec3(np.zeros(3) if accel is None else accel.offset_g)
    studio_g = _vec3(np.zeros(3) if gyro_offset_dps is None else gyro_offset_dps)
    return FirmwareOffsets(key, studio_a, studio_g, _vec3(a), _vec3(gy), au, gu, tuple(notes))


# ----------------------------------------------------------------------------------------------
# Persistence in the per-board calibration file (studio/calibration/store.py), section "accel"

STORE_SECTION = "accel"


def save_accel(board_key: str, cal: AccelCalibration, fit: AccelFit | None = None, store_dir=None):
    """Stores `cal` as the board's current accelerometer calibration; returns the file's path.

    The stored object is `cal.to_json()` (with its convention) plus, when `fit` is given, the
    residual, the pose count and the reasons. Raises OSError only when the directory cannot be written.
    """
    from studio.calibration.store import save_section

    value = cal.to_json()
    value["units"] = {"offset_g": "g", "gain_inv": "dimensionless", "flat_rotation": "dimensionless"}
    if fit is not None:
        value.update(residual_mg=fit.residual_mg, residual_loo_mg=fit.residual_loo_mg,
                     positions_used=fit.positions_used, accepted=fit.accepted, reasons=list(fit.reasons))
    return save_section(board_key, STORE_SECTION, value, store_dir)


def load_accel(board_key: str, store_dir=None) -> tuple[AccelCalibration | None, str | None]:
    """(the stored accelerometer calibration, error): (None, None) when none is stored."""
    from studio.calibration.store import board_file, load_section

    obj, err = load_section(board_key, STORE_SECTION, store_dir)
    if obj is None:
        return None, err
    try:
        return AccelCalibration.from_json(obj), None
    except ValueError as exc:
        return None, f"{board_file(board_key, store_dir)}: {exc}"
