"""Magnetic calibration figures: simulated phone-like distortion, poor coverage, bad input, BROAD, timing.

Run:  /tmp/venv/bin/python benchmarks/magcal.py [--data ../shared/data/broad] [--seeds 5]

1. Phone-like distortion (simulated here with numpy, no studio.simulator): |V| = 1000 µT in a random
   direction, W symmetric with gains 0.85–1.15 and off-diagonals up to ±0.08, B = 48 µT, 1 µT rms white
   noise per axis, 90 s of smooth random tumbling at 100 Hz (angular rate a sum of random sinusoids, about
   60–130 °/s). Truth W is constructed *symmetric*, so invW is identifiable (a non-symmetric W is only
   identifiable up to a rotation). Because invW is normalised to unit determinant, the comparable truths are
   invW_true · det(W)^⅓ and B_true = 48 · det(W)^⅓. Reported: |V − V_true|, |B − B_true| and
   ‖invW − invW_true‖_F / ‖invW_true‖_F, target 0.25 µT, 0.25 µT and 0.5 %.
2. Poor coverage: the board turns about one axis only (with ±2° of wobble); the calibrator must not accept
   a 10-element fit and must say why.
3. Degenerate input: a constant vector, NaN rows, 10⁹ µT spikes mixed into a good tumble.
4. Real data, BROAD (Laidig et al., Data 6(7):72, 2021, CC-BY-4.0) trials with a magnet attached
   (32_*, 34_*). Reference hard iron V_ref: for the hard-iron-only model m_raw = R(q)ᵀ·b_earth + V, with
   R(q) the optical rotation IMU→ENU (w x y z, NaN dropouts skipped), m_raw − V = R(q)ᵀ·b is linear in the
   six unknowns (b_earth in ENU, V), so one linear least-squares solve over every valid sample gives both.
   Reported: |V − V_ref| for the live calibrator (fed every sample in order, `step()` every 20 samples), and
   for a plain 4-parameter sphere fit on all samples as the baseline.
5. Refit time on a full buffer: median and 95th percentile of `step(force=True)` and of `add()`.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from studio.calibration.magcal import MagCalibrator, MagCalParams  # noqa: E402
from studio.calibration.magnetic import MagFit, solve  # noqa: E402
from studio.rotations import nxp_matrix_from_quat_np, quat_mul, quat_mul_np, quat_normalise_np  # noqa: E402


def world_to_body(q: np.ndarray) -> np.ndarray:
    """N×3×3 matrices R(q)ᵀ taking world vectors into body axes, of N×4 body → world (w, x, y, z)."""
    return nxp_matrix_from_quat_np(quat_normalise_np(q))


def tumble(n: int, rate_hz: float, rng: np.random.Generator, rate_dps: float = 90.0,
           axes: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> np.ndarray:
    """N×4 body→world quaternions of a smooth random rotation; `axes` weights the body rates."""
    t = np.arange(n) / rate_hz
    w = np.zeros((n, 3))
    for ax in range(3):
        for _ in range(4):
            w[:, ax] += np.sin(2 * np.pi * rng.uniform(0.02, 0.3) * t + rng.uniform(0, 2 * np.pi))
    w *= np.radians(rate_dps) / math.sqrt(2.0) * np.asarray(axes)
    qs = np.empty((n, 4))
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for i in range(n):
        qs[i] = q
        rate = float(np.linalg.norm(w[i]))
        half = rate / rate_hz / 2.0
        axis = w[i] / rate if rate > 0 else np.zeros(3)
        dx, dy, dz = axis * math.sin(half)
        q = np.array(quat_mul(tuple(q), (math.cos(half), dx, dy, dz)))
        q /= np.linalg.norm(q)
    return qs


def one_axis(n: int, rate_hz: float, rng: np.random.Generator, wobble_deg: float = 2.0) -> np.ndarray:
    """N×4 quaternions turning about the world vertical only (yaw 0…720°), tilted ±wobble_deg slowly."""
    t = np.arange(n) / rate_hz
    yaw = np.radians(720.0) * t / t[-1]
    tilt = np.radians(wobble_deg) * np.sin(2 * np.pi * 0.2 * t + rng.uniform(0, 2 * np.pi))
    qz = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], 1)
    qx = np.stack([np.cos(tilt / 2), np.sin(tilt / 2), 0 * tilt, 0 * tilt], 1)
    return quat_mul_np(qz, qx)


def phone_case(seed: int, seconds: float = 90.0, rate_hz: float = 100.0, motion: str = "tumble",
               noise_ut: float = 1.0):
    """(raw mag N×3, accel N×3 in g, t_s, truth dict) for the phone-like distortion."""
    rng = np.random.default_rng(seed)
    n = int(seconds * rate_hz)
    quats = tumble(n, rate_hz, rng) if motion == "tumble" else one_axis(n, rate_hz, rng)
    to_body = world_to_body(quats)
    incl = math.radians(60.0)
    b_world = 48.0 * np.array([0.0, math.cos(incl), -math.sin(incl)])  # ENU, dipping north
    body = np.einsum("nij,j->ni", to_body, b_world)
    accel = np.einsum("nij,j->ni", to_body, np.array([0.0, 0.0, 1.0]))
    d = rng.normal(size=3)
    v = d / np.linalg.norm(d) * 1000.0
    w = np.diag(rng.uniform(0.85, 1.15, 3))
    off = rng.uniform(-0.08, 0.08, 3)
    w[0, 1] = w[1, 0] = off[0]
    w[0, 2] = w[2, 0] = off[1]
    w[1, 2] = w[2, 1] = off[2]
    raw = body @ w.T + v + rng.normal(0.0, noise_ut, (n, 3))
    k = np.linalg.det(w) ** (1.0 / 3.0)
    truth = {"V": v, "invW": np.linalg.inv(w) * k, "B": 48.0 * k, "incl_deg": 60.0}
    return raw, accel, np.arange(n) / rate_hz, truth


def run_live(raw: np.ndarray, accel: np.ndarray | None, t_s: np.ndarray | None, every: int = 20,
             params: MagCalParams = MagCalParams()) -> MagCalibrator:
    cal = MagCalibrator(params)
    for i in range(len(raw)):
        cal.add(raw[i], None if accel is None else accel[i], None if t_s is None else float(t_s[i]))
        if i % every == every - 1:
            cal.step()
    cal.step(force=True)
    return cal


def errors(c, truth) -> tuple[float, float, float]:
    dv = float(np.linalg.norm(np.asarray(c.hard_iron_ut) - truth["V"]))
    db = abs(c.field_ut - truth["B"])
    dw = float(np.linalg.norm(np.asarray(c.soft_iron_inv) - truth["invW"]) / np.linalg.norm(truth["invW"]) * 100)
    return dv, db, dw


def bench_phone(seeds: int) -> None:
    print("1. phone-like distortion, |V| = 1000 µT, 90 s tumble at 100 Hz, 1 µT noise (truth W symmetric;")
    print("   invW compared after unit-det normalisation of both)")
    print(f"   {'seed':>4} {'model':>5} {'|dV| µT':>8} {'|dB| µT':>8} {'dinvW %':>8} {'fit %':>6} {'gaps %':>6} "
          f"{'incl err °':>10} {'points':>6} | plain 10-el on all 9000: |dV| |dB| dinvW%")
    rows = []
    for seed in range(seeds):
        raw, accel, t, truth = phone_case(seed)
        c = run_live(raw, accel, t).calibration
        ref = solve(raw, 10)
        if c is None:
            print(f"   {seed:>4} no calibration")
            continue
        dv, db, dw = errors(c, truth)
        rows.append((dv, db, dw))
        r = errors(ref, truth) if isinstance(ref, MagFit) else (math.nan,) * 3
        incl = abs(c.inclination_deg - truth["incl_deg"]) if c.inclination_deg is not None else math.nan
        print(f"   {seed:>4} {c.model:>5} {dv:8.3f} {db:8.3f} {dw:8.3f} {c.fit_error_pct:6.2f} {c.gaps_pct:6.1f} "
              f"{incl:10.2f} {c.points_used:>6} | {r[0]:.3f} {r[1]:.3f} {r[2]:.3f}")
    a = np.array(rows)
    print(f"   median |dV| {np.median(a[:, 0]):.3f} µT (max {a[:, 0].max():.3f}), |dB| {np.median(a[:, 1]):.3f} µT "
          f"(max {a[:, 1].max():.3f}), dinvW {np.median(a[:, 2]):.3f} % (max {a[:, 2].max():.3f}); "
          "targets 0.25 / 0.25 / 0.5")


def bench_poor_coverage() -> None:
    print("2. poor coverage: 60 s turning about the vertical only (two turns, ±2° of tilt)")
    raw, accel, t, truth = phone_case(7, seconds=60.0, motion="one_axis")
    cal = run_live(raw, accel, t)
    c = cal.calibration
    print(f"   state {cal.state.value}, model in use {c.model if c else None}, 10-element accepted: "
          f"{bool(c and c.model == 10)}")
    for r in cal.progress.reasons:
        print(f"   reason: {r}")


def bench_degenerate() -> None:
    print("3. degenerate input")
    cal = run_live(np.tile([30.0, -5.0, 20.0], (3000, 1)), None, None)
    print(f"   constant vector: state {cal.state.value}, calibration {cal.calibration}, reasons {list(cal.progress.reasons)}")
    raw, accel, t, truth = phone_case(3)
    rng = np.random.default_rng(5)
    bad = raw.copy()
    bad[rng.choice(len(bad), 300, replace=False)] = np.nan
    spikes = rng.choice(len(bad), 100, replace=False)
    bad[spikes] = rng.choice([-1e9, 1e9], (100, 3))
    mild = rng.choice(len(bad), 30, replace=False)
    bad[mild] += rng.uniform(-400, 400, (30, 3))  # within range, far off the ellipsoid
    cal = run_live(bad, accel, t)
    c = cal.calibration
    st = cal.progress.buffer
    dv, db, dw = errors(c, truth) if c else (math.nan,) * 3
    finite = c is not None and all(math.isfinite(x) for x in c.hard_iron_ut + (c.field_ut,))
    print(f"   300 NaN rows + 100 spikes of 1e9 + 30 rows 400 µT off: model {c.model if c else None}, "
          f"|dV| {dv:.3f} µT, |dB| {db:.3f}, dinvW {dw:.3f} %, all finite {finite}; refused nonfinite "
          f"{st.rejected_nonfinite}, out of range {st.rejected_range}; left out of the last fit as outliers "
          f"{cal.last_trial.outliers if cal.last_trial else 'n/a'}")


def _design(quat: np.ndarray) -> np.ndarray:
    """Rows of m = R(q)ᵀ·b + V per sample: N×3×6 for the unknowns (b_ENU, V)."""
    rt = world_to_body(quat)
    return np.concatenate([rt, np.broadcast_to(np.eye(3), rt.shape)], axis=2)


def broad_reference(mag: np.ndarray, quat: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(V_ref, b_earth ENU, rms residual µT) from m = R(q)ᵀ·b + V by linear least squares (NaN skipped)."""
    ok = np.all(np.isfinite(quat), axis=1) & np.all(np.isfinite(mag), axis=1)
    a = _design(quat[ok]).reshape(-1, 6)
    sol, *_ = np.linalg.lstsq(a, mag[ok].reshape(-1), rcond=None)
    resid = a @ sol - mag[ok].reshape(-1)
    return sol[3:], sol[:3], float(np.sqrt(np.mean(resid ** 2)))


def magnet_phase(mag: np.ndarray, quat: np.ndarray, movement: np.ndarray, rate_hz: float,
                 guard_s: float = 3.0) -> tuple[np.ndarray, float]:
    """Mask of the samples with the magnet on, and the change time (s).

    In these trials the magnet is attached for the first part of the movement and taken off later (the
    windowed reference jumps from V ≈ 13 or 58 µT to V ≈ 0). The change point is found by least squares:
    one earth field, one V before and one after t_c, t_c on a 1 s grid; ±guard_s around it is left out.
    The phase with the larger |V| is the magnet phase.
    """
    t = np.arange(len(mag)) / rate_hz
    ok = movement & np.all(np.isfinite(quat), axis=1) & np.all(np.isfinite(mag), axis=1)
    sub = np.flatnonzero(ok)[::4]
    a = _design(quat[sub])
    y = mag[sub].reshape(-1)
    t_sub = t[sub]
    best = (math.inf, 0.0, None)
    for tc in np.arange(t_sub[0] + 10.0, t_sub[-1] - 10.0, 1.0):
        keep = np.abs(t_sub - tc) > guard_s
        before = (t_sub < tc)[keep]
        ak = a[keep]
        rows = np.concatenate([ak[:, :, :3], ak[:, :, 3:] * before[:, None, None],
                               ak[:, :, 3:] * ~before[:, None, None]], axis=2).reshape(-1, 9)
        yk = mag[sub][keep].reshape(-1)
        sol, *_ = np.linalg.lstsq(rows, yk, rcond=None)
        rms = float(np.sqrt(np.mean((rows @ sol - yk) ** 2)))
        if rms < best[0]:
            best = (rms, float(tc), sol)
    _, tc, sol = best
    first_is_magnet = np.linalg.norm(sol[3:6]) >= np.linalg.norm(sol[6:9])
    side = (t < tc - guard_s) if first_is_magnet else (t > tc + guard_s)
    return ok & side, tc


def bench_broad(data: Path) -> None:
    print("4. BROAD, magnet attached (V_ref from optical ground truth, hard-iron-only model, magnet phase)")
    import scipy.io

    files = sorted(data.glob("32_*.mat")) + sorted(data.glob("34_*.mat"))
    if not files:
        print(f"   no BROAD trials 32_*/34_* in {data}")
        return
    for f in files:
        d = scipy.io.loadmat(f)
        mag = np.asarray(d["imu_mag"], dtype=float)
        acc = np.asarray(d["imu_acc"], dtype=float) / 9.81
        quat = np.asarray(d["opt_quat"], dtype=float)
        movement = np.asarray(d["movement"]).ravel().astype(bool)
        rate = float(np.asarray(d["sampling_rate"]).ravel()[0])
        phase, tc = magnet_phase(mag, quat, movement, rate)
        idx = np.flatnonzero(phase)
        first, last = idx[0], idx[-1]
        v_ref, b_earth, rms = broad_reference(mag[phase], quat[phase])
        print(f"   {f.name}: magnet phase {first / rate:.0f}–{last / rate:.0f} s (taken off at ≈{tc:.0f} s), "
              f"V_ref {np.round(v_ref, 2).tolist()} µT (|V_ref| {np.linalg.norm(v_ref):.1f}), |b_earth| "
              f"{np.linalg.norm(b_earth):.1f} µT, reference residual {rms:.2f} µT rms per axis")
        seg = slice(first, last + 1)  # every sample of the phase, optical dropouts included
        sphere = solve(mag[seg], 4)
        if isinstance(sphere, MagFit):
            print(f"      plain sphere fit on all {last + 1 - first} phase samples: |V − V_ref| "
                  f"{np.linalg.norm(np.asarray(sphere.hard_iron_ut) - v_ref):.2f} µT, fit {sphere.fit_error_pct:.2f} %")
        cal = run_live(mag[seg], acc[seg], np.arange(first, last + 1) / rate)
        c = cal.calibration
        if c is None:
            print(f"      live calibrator: no calibration; reasons {list(cal.progress.reasons)}")
            continue
        incl = "n/a" if c.inclination_deg is None else f"{c.inclination_deg:.1f}°"
        dip = math.degrees(math.asin(-b_earth[2] / np.linalg.norm(b_earth)))
        print(f"      live calibrator: model {c.model}, |V − V_ref| {np.linalg.norm(np.asarray(c.hard_iron_ut) - v_ref):.2f}"
              f" µT, B {c.field_ut:.1f} µT, fit {c.fit_error_pct:.2f} %, gaps {c.gaps_pct:.1f} %, wobble "
              f"{c.wobble_pct:.1f} %, inclination {incl} (optical {dip:.1f}°), {c.points_used} points")
        for r in cal.progress.reasons:
            print(f"      reason: {r}")
        for m in (4, 7, 10):
            r = solve(cal.points(), m)
            if isinstance(r, MagFit):
                print(f"      its buffer, forced {m:>2}-element: |V − V_ref| "
                      f"{np.linalg.norm(np.asarray(r.hard_iron_ut) - v_ref):.2f} µT, fit {r.fit_error_pct:.2f} %")


def bench_timing() -> None:
    print("5. timing on a full buffer")
    raw, accel, t, truth = phone_case(11)
    params = MagCalParams()
    cal = MagCalibrator(params)
    add_times = []
    for i in range(len(raw)):
        t0 = time.perf_counter()
        cal.add(raw[i], accel[i], float(t[i]))
        add_times.append(time.perf_counter() - t0)
        if i % 20 == 19:
            cal.step()
    step_times = []
    for _ in range(30):
        t0 = time.perf_counter()
        cal.step(force=True)
        step_times.append(time.perf_counter() - t0)
    a = np.array(add_times[len(add_times) // 2:]) * 1e6
    s = np.array(step_times) * 1e3
    print(f"   buffer {len(cal.points())} points: step(force=True) median {np.median(s):.2f} ms, p95 "
          f"{np.percentile(s, 95):.2f} ms; add() median {np.median(a):.1f} µs, p99 {np.percentile(a, 99):.1f} µs")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "broad")
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    bench_phone(args.seeds)
    bench_poor_coverage()
    bench_degenerate()
    bench_broad(args.data)
    bench_timing()
    return 0


if __name__ == "__main__":
    sys.exit(main())
