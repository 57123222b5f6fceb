"""Benchmark: precision accelerometer calibration on a simulated 277-position robot and on IMU-TK real data.

    python benchmarks/accelcal.py [--data /work/shared/data] [--seed N]

Simulated robot (the seed's set-up): 277 positions on the 1 g sphere, 1.5 s each at 100 Hz, 1.3 mg rms
noise, smooth 0.8 s turns between positions. Truth: W = a 1° rotation × gains 0.98-1.03 × cross-axis
terms ±0.005, offsets up to ±40 mg. Printed: pose detection, recovered offsets (mg), the error of the
symmetric part of invW (Frobenius; the polar factor is what a sphere fit can identify), tilt error after R0.

Real data: IMU-TK's xsens_acc.mat (raw counts, timestamps) with xsens_gyro.mat for stillness. The residual
rms of |a| − 1 g over the static poses after the 4-, 7- and 10-element fits, and leave-one-out for 10.

`simulate_robot` is also used by the tests as a known-truth generator.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from studio.calibration.accel import (  # noqa: E402
    AccelFitParams,
    calibrate_detection,
    calibrate_poses,
    fit_sphere,
    polar_symmetric,
)
from studio.calibration.poses import PoseParams, detect_poses  # noqa: E402
from studio.rotations import (quat_from_axis_angle, quat_from_matrix, quat_mul, quat_to_matrix,  # noqa: E402
                              shortest_arc, slerp)


@dataclass(frozen=True)
class RobotTruth:
    w: np.ndarray
    """Forward distortion: raw = W·g_board + V."""
    offset_g: np.ndarray
    up_dirs: np.ndarray
    """Per position, the true up direction in board axes (what an ideal accelerometer reads, g)."""
    gyro_offset_dps: np.ndarray

    @property
    def gain_inv_symmetric(self) -> np.ndarray:
        return polar_symmetric(np.linalg.inv(self.w))


def _rot(axis, angle_rad: float) -> np.ndarray:
    return np.array(quat_to_matrix(quat_from_axis_angle(tuple(float(c) for c in axis), math.degrees(angle_rad))))


def _board_to_world(up_board: np.ndarray, yaw_rad: float) -> np.ndarray:
    """A rotation R (board → world, z up) with Rᵀ·e_z = up_board, and a yaw about the vertical."""
    # upside down, the tilt is the half turn about board x (as the accelerometer's flat rotation)
    tilt = shortest_arc(tuple(float(c) for c in up_board), (0.0, 0.0, 1.0), opposite_axis=(1.0, 0.0, 0.0))
    return np.array(quat_to_matrix(quat_mul(quat_from_axis_angle((0.0, 0.0, 1.0), math.degrees(yaw_rad)), tilt)))


def _slerp_rotations(r0: np.ndarray, r1: np.ndarray, f: np.ndarray) -> list[np.ndarray]:
    q0, q1 = quat_from_matrix(r0), quat_from_matrix(r1)
    return [np.array(quat_to_matrix(slerp(q0, q1, float(fi)))) for fi in f]


def fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = math.pi * (1 + 5 ** 0.5) * i
    rr = np.sqrt(1 - z * z)
    return np.column_stack([rr * np.cos(phi), rr * np.sin(phi), z])


def simulate_robot(
    n_positions: int = 277,
    hold_s: float = 1.5,
    move_s: float = 0.8,
    rate_hz: float = 100.0,
    noise_g: float = 0.0013,
    seed: int = 1,
    up_dirs: np.ndarray | None = None,
    truth_w: np.ndarray | None = None,
    truth_offset_g: np.ndarray | None = None,
):
    """A multi-position recording: (t_s, accel_g N×3, gyro_dps N×3, truth). Position 0 is exactly flat."""
    rng = np.random.default_rng(seed)
    if truth_w is None:
        rot = _rot(rng.normal(size=3), math.radians(1.0))
        gains = np.diag(rng.uniform(0.98, 1.03, 3))
        cross = np.eye(3) + np.where(np.eye(3) > 0, 0.0, rng.uniform(-0.005, 0.005, (3, 3)))
        truth_w = rot @ gains @ cross
    if truth_offset_g is None:
        truth_offset_g = rng.uniform(-0.040, 0.040, 3)
    if up_dirs is None:
        dirs = fibonacci_sphere(n_positions - 1)
        up_dirs = np.vstack([[0.0, 0.0, 1.0], dirs[rng.permutation(len(dirs))]])
    gyro_offset = rng.uniform(-3, 3, 3)
    hold_n = int(round(hold_s * rate_hz))
    move_n = int(round(move_s * rate_hz))
    rots = [_board_to_world(u, rng.uniform(-math.pi, math.pi)) for u in up_dirs]
    frames: list[np.ndarray] = []
    for k, r in enumerate(rots):
        frames.extend([r] * hold_n)
        if k + 1 < len(rots):
            f = np.arange(1, move_n + 1) / (move_n + 1)
            smooth = f * f * (3 - 2 * f)  # eases in and out, as a robot arm does
            frames.extend(_slerp_rotations(r, rots[k + 1], smooth))
    rs = np.array(frames)
    n = len(rs)
    t = np.arange(n) / rate_hz
    g_board = rs[:, 2, :]  # Rᵀ·e_z: world up in board axes, the specific force at rest
    accel = g_board @ truth_w.T + truth_offset_g + rng.normal(0, noise_g, (n, 3))
    # Board-frame rate from consecutive orientations: ω× ≈ log(R_kᵀ R_{k+1}) · rate.
    gyro = np.zeros((n, 3))
    d = np.einsum("nji,njk->nik", rs[:-1], rs[1:])
    gyro[:-1] = np.degrees(0.5 * np.column_stack([d[:, 2, 1] - d[:, 1, 2], d[:, 0, 2] - d[:, 2, 0],
                                                  d[:, 1, 0] - d[:, 0, 1]]) * rate_hz)
    gyro += gyro_offset + rng.normal(0, 0.1, (n, 3))
    return t, accel, gyro, RobotTruth(truth_w, truth_offset_g, np.asarray(up_dirs), gyro_offset)


def _sim_report(seed: int) -> None:
    t, accel, gyro, truth = simulate_robot(seed=seed)
    t0 = time.perf_counter()
    det = detect_poses(accel, gyro, t)
    t_det = time.perf_counter() - t0
    t0 = time.perf_counter()
    fit = calibrate_detection(det)
    t_fit = time.perf_counter() - t0
    cal = fit.calibration
    off_err_mg = (np.array(cal.offset_g) - truth.offset_g) * 1000
    sym_err = np.linalg.norm(np.array(cal.gain_inv) - truth.gain_inv_symmetric)
    # What is left is M = R0ᵀ·invW·W (ideal: a turn about the vertical, which an accelerometer cannot see).
    mrot = cal.matrix() @ truth.w
    u, _, vt = np.linalg.svd(mrot)
    q = u @ vt
    z_err = math.degrees(math.acos(min(1.0, float(q[2, 2]))))
    d = truth.up_dirs
    md = d @ mrot.T
    qd = d @ q.T
    dir_err = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", md, qd) / np.linalg.norm(md, axis=1), -1, 1)))
    print(f"simulated robot (seed {seed}): {len(truth.up_dirs)} positions, {len(t)} samples")
    print(f"  poses detected {len(det.poses)} (short runs {det.short_runs}, rejected {len(det.rejected)}); "
          f"detection {t_det * 1000:.0f} ms, fit {t_fit * 1000:.0f} ms")
    print(f"  model {fit.model}, accepted {fit.accepted}, residual {fit.residual_mg:.3f} mg rms, dilution {fit.dilution:.2f}")
    print(f"  offset error mg: [{', '.join(f'{v:+.4f}' for v in off_err_mg)}]  (max |err| {np.abs(off_err_mg).max():.4f} mg; target 0.1)")
    print(f"  symmetric invW error (Frobenius): {sym_err:.2e}  (target 2e-4)")
    print(f"  after R0: tilt of the vertical {z_err:.4f} deg; direction error from gains {dir_err.max():.4f} deg max")
    print(f"  reasons: {list(fit.reasons) or 'none'}")


def load_imu_tk(data_dir: Path):
    """IMU-TK xsens recordings: t_s, accel counts (offset-binary, centred), gyro counts (centred)."""
    acc = np.loadtxt(data_dir / "imu_tk" / "xsens_acc.mat")
    gyr = np.loadtxt(data_dir / "imu_tk" / "xsens_gyro.mat")
    n = min(len(acc), len(gyr))
    return acc[:n, 0], acc[:n, 1:4], gyr[:n, 1:4]


def _real_report(data_dir: Path) -> None:
    t, acc_counts, gyr_counts = load_imu_tk(data_dir)
    # Offset-binary 16-bit counts: centre at 32768, then an approximate scale for conditioning
    # (the median |a| over the recording, which is mostly static); the fit finds the true scale.
    centred = acc_counts - 32768.0
    approx_counts_per_g = float(np.median(np.linalg.norm(centred, axis=1)))
    accel_g = centred / approx_counts_per_g
    # Gyro counts → °/s with an assumed ~109 counts per °/s (a ±300 °/s 16-bit part); used only for
    # stillness, where the thresholds are generous against this uncertainty.
    gyro_dps = (gyr_counts - np.median(gyr_counts, axis=0)) / 109.0
    det = detect_poses(accel_g, gyro_dps, t, PoseParams(min_pose_s=1.0))
    det_acc = detect_poses(accel_g, None, t, PoseParams(min_pose_s=1.0))
    print(f"IMU-TK xsens: {len(t)} samples, {t[-1] - t[0]:.0f} s, approx {approx_counts_per_g:.0f} counts/g")
    print(f"  static poses: {len(det.poses)} with gyro stillness ({len(det_acc.poses)} accelerometer only); "
          f"short runs {det.short_runs}, rejected {len(det.rejected)}")
    means = np.array([p.mean_g for p in det.poses if not p.saturated])
    for model in (4, 7, 10):
        fit = calibrate_poses(means, AccelFitParams(model=model))
        print(f"  {model:2d}-element: residual {fit.residual_mg:.3f} mg rms, accepted {fit.accepted}")
    fit = calibrate_poses(means)
    scale = approx_counts_per_g / np.linalg.eigvalsh(np.array(fit.calibration.gain_inv))
    print(f"  auto: model {fit.model}, residual {fit.residual_mg:.3f} mg rms, dilution {fit.dilution:.2f}; "
          f"counts/g per principal axis {np.round(scale, 1).tolist()}")
    # Leave-one-out: fit without pose k, score pose k.
    loo = []
    for k in range(len(means)):
        sf = fit_sphere(np.delete(means, k, axis=0), 10)
        loo.append(np.linalg.norm(sf.gain_inv @ (means[k] - sf.offset)) - 1.0)
    print(f"  10-element leave-one-out: {math.sqrt(np.mean(np.square(loo))) * 1000:.3f} mg rms")
    print("  reference (accuracy.md): 0.12 mg rms (9-parameter), 0.15 mg leave-one-out, 3.4 mg bias+scale")


def _bad_inputs_report() -> None:
    """Each kind of bad input named in issue 9, and the reasons the calibration gives."""
    rng = np.random.default_rng(0)
    print("bad inputs (rejections, never a crash):")
    t, accel, gyro, _ = simulate_robot(n_positions=3, seed=5)
    cases = {"too few poses": (accel, gyro, t)}
    ang = np.radians(np.arange(0, 360, 30))
    ups = np.column_stack([np.zeros_like(ang), np.cos(ang), np.sin(ang)])
    t, accel, gyro, _ = simulate_robot(up_dirs=ups, seed=6)
    cases["all poses in one plane"] = (accel, gyro, t)
    t, accel, gyro, _ = simulate_robot(n_positions=12, seed=7)
    knocked = accel.copy()
    for k in range(0, len(t), 60):  # a knock every 0.6 s
        knocked[k:k + 4] += rng.normal(0, 0.2, 3)
    cases["motion during the static poses"] = (knocked, gyro, t)
    cases["saturation (a ±1 g part)"] = (np.clip(accel * 1.05, -1.0, 1.0), gyro, t)
    for name, (a, g, tt) in cases.items():
        fit = calibrate_detection(detect_poses(a, g, tt))
        print(f"  {name}: accepted {fit.accepted}, model {fit.model}, poses {fit.positions_used}")
        for r in fit.reasons[:4]:
            print(f"      - {r}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("/work/shared/data"), help="the shared data directory")
    ap.add_argument("--seed", type=int, nargs="*", default=[1, 2, 3])
    args = ap.parse_args(argv)
    for s in args.seed:
        _sim_report(s)
    _bad_inputs_report()
    if (args.data / "imu_tk" / "xsens_acc.mat").exists():
        _real_report(args.data)
    else:
        print(f"no IMU-TK data under {args.data}: skipped the real-data figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
