"""The studio's filters on real phone walks (Inria tyrex, Nexus 5, motion-capture truth) beside VQF, scored by the data's own protocol.

Data: ../shared/data/tyrex/ (README there: 24 sequences, two subjects, six carrying modes, a clean area
`NoDist` and a magnetically disturbed building `Dist`; CeCILL v2.1, cite T. Michel, P. Genevès,
H. Fourati, N. Layaïda, "On Attitude Estimation with Smartphones", PerCom 2017). The archive is
unpacked once into --cache (default /tmp/tyrex_cache), where VQF's outputs are cached as well.

Protocol (the README's "How to score"):
  * inputs: accelerometer (g), Android's bias-compensated gyro (°/s), and the magnetometer minus
    Android's hard-iron estimate held sample by sample (the input VQF 9D gets); times are the gyro's;
  * evaluation samples: aligned time t_ref = t − reference.t_s[0] in [0, 120] s, both 60 Hz reference
    frames around it valid; the reference is slerped between them;
  * error: acos(2⟨q_est, q_ref⟩² − 1) in degrees, averaged over the evaluation samples;
  * heading: 9-D filters get the fixed WMM2015 declination (magnetic → true north, −1.475°); 6-D filters
    one constant heading offset fitted on the whole window ("fitall"); "tilt" is the heading-free error.
  * VQF: the `vqf` package with its defaults at Ts = the median gyro period.

Usage: python benchmarks/tyrex.py [--data ../shared/data/tyrex] [--algorithms kalman9,kalman6]
       [--sequences Jakob_Nexus5_NoDist_Texting,...] [--set name=value ...] [--json] [--cv]
       (--cv: leave-one-subject-out tuning, benchmarks/phone_cv.py)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tarfile
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from studio.fusion import KalmanParams, make_estimator  # noqa: E402
from studio.fusion.frames import enu_quat_from_frame_np  # noqa: E402
from studio.rotations import quat_conj_np, quat_mul_np  # noqa: E402

G = 9.80665
DECLINATION_RAD = math.radians(1.4750856)  # WMM2015 at the site (README): magnetic → true north
REF_HZ = 60.0  # the reference's frame rate, exact (do not estimate it from the rounded times)
WINDOW_S = 120.0
SIX_D = {"kalman6", "vqf6d"}
VQF = ("vqf9d", "vqf6d")
DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "tyrex"


def unpack(data: Path, cache: Path) -> Path:
    """The folder holding the sequences: `data` itself if unpacked, else the archive unpacked into `cache`."""
    if any(data.glob("*_Nexus5_*/imu.csv")):
        return data
    out = cache / "tyrex"
    if not any(out.glob("*_Nexus5_*/imu.csv")):
        cache.mkdir(parents=True, exist_ok=True)
        with tarfile.open(data / "tyrex_nexus5.tar.xz", "r:xz") as tf:
            tf.extractall(cache, filter="data")
    return out


def extract_sequence(archive: Path, name: str, out: Path) -> Path:
    """Unpacks only sequence `name` of the tyrex archive into `out`; the folder holding it (tests: one walk)."""
    with tarfile.open(archive, "r:xz") as tf:
        members = [m for m in tf.getmembers() if f"/{name}/" in f"/{m.name}"]
        tf.extractall(out, members=members, filter="data")
    return next(p.parent.parent for p in out.rglob("imu.csv"))


def sequence_names(folder: Path) -> list[str]:
    return sorted(p.parent.name for p in folder.glob("*_Nexus5_*/imu.csv"))


def describe(name: str) -> dict:
    """subject, area (clean / disturbed) and carrying mode from a name like Jakob_Nexus5_NoDist_Texting."""
    subject, _, dist, mode = name.split("_")
    return {"subject": subject, "area": "clean" if dist == "NoDist" else "disturbed", "mode": mode}


def _csv(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def load_sequence(folder: Path, name: str) -> dict:
    """One sequence's inputs (studio units) and its reference, as arrays."""
    d = folder / name
    imu = _csv(d / "imu.csv")
    bias = _csv(d / "android_mag_bias.csv")
    t = imu[:, 0]
    held = bias[np.clip(np.searchsorted(bias[:, 0], t, side="right") - 1, 0, len(bias) - 1), 1:4]
    return {"name": name, **describe(name), "t_s": t, "accel_g": imu[:, 1:4], "gyro_dps": imu[:, 4:7],
            "mag_raw_ut": imu[:, 7:10], "mag_ut": imu[:, 7:10] - held, "reference": _csv(d / "reference.csv")}


def first_seconds(seq: dict, duration_s: float) -> dict:
    """The sequence cut to its first duration_s of samples (the reference is kept whole; tests: a short walk)."""
    keep = seq["t_s"] < seq["t_s"][0] + duration_s
    return {k: (v[keep] if k in ("t_s", "accel_g", "gyro_dps", "mag_raw_ut", "mag_ut") else v) for k, v in seq.items()}


def _slerp(qa: np.ndarray, qb: np.ndarray, u: np.ndarray) -> np.ndarray:
    c = np.sum(qa * qb, axis=1)
    qb = np.where(c[:, None] < 0.0, -qb, qb)
    ang = np.arccos(np.clip(np.abs(c), 0.0, 1.0))
    s = np.sin(ang)
    small = s < 1e-9
    s = np.where(small, 1.0, s)
    wa = np.where(small, 1.0 - u, np.sin((1.0 - u) * ang) / s)
    wb = np.where(small, u, np.sin(u * ang) / s)
    q = wa[:, None] * qa + wb[:, None] * qb
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def reference_at(seq: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(reference quaternions at the gyro times, evaluation mask, aligned times t_ref in s)."""
    ref = seq["reference"]
    t_ref = seq["t_s"] - ref[0, 0]
    x = t_ref * REF_HZ
    k = np.clip(np.floor(x).astype(int), 0, len(ref) - 2)
    ok = (t_ref >= 0.0) & (t_ref <= WINDOW_S) & (ref[k, 1] > 0) & (ref[k + 1, 1] > 0)
    qa, qb = np.nan_to_num(ref[k, 2:6]), np.nan_to_num(ref[k + 1, 2:6])
    qa[~ok] = qb[~ok] = (1.0, 0.0, 0.0, 0.0)
    return _slerp(qa, qb, x - k), ok, t_ref


def _about_up(angle_rad) -> np.ndarray:
    a = np.broadcast_to(np.asarray(angle_rad, dtype=float), (1,)) if np.ndim(angle_rad) == 0 else angle_rad
    z = np.zeros_like(a)
    return np.column_stack([np.cos(a / 2), z, z, np.sin(a / 2)])


def fitted_heading_rad(q_est: np.ndarray, q_ref: np.ndarray) -> float:
    """The constant rotation δ about the world vertical maximising Σ⟨qz(δ)·q_est, q_ref⟩² (closed form)."""
    e = quat_mul_np(q_ref, quat_conj_np(q_est))[:, [0, 3]]
    w, v = np.linalg.eigh(e.T @ e)
    c, s = v[:, -1]
    return 2.0 * math.atan2(s, c)


def angle_deg(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    c = np.sum(qa * qb, axis=1) / np.linalg.norm(qa, axis=1) / np.linalg.norm(qb, axis=1)
    return np.degrees(np.arccos(np.clip(2.0 * c * c - 1.0, -1.0, 1.0)))


def tilt_deg(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Angle between the world vertical seen in the body frame by each quaternion (heading-free)."""
    def up_in_body(q):
        w, x, y, z = q.T
        return np.column_stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
    a, b = up_in_body(qa), up_in_body(qb)
    c = np.sum(a * b, axis=1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def score(q_est: np.ndarray, seq: dict, six_d: bool) -> dict:
    """Mean errors (°) of board → ENU quaternions at the gyro times: `error` (declination for 9-D, one fitted
    heading offset for 6-D) and `tilt`. Samples where the estimate is missing count as 180°."""
    q_ref, ok, _ = reference_at(seq)
    qe, qr = q_est[ok], q_ref[ok]
    missing = ~np.isfinite(qe).all(axis=1)
    qe = np.where(missing[:, None], (0.0, 1.0, 0.0, 0.0), qe)  # counted as far off, never dropped
    if six_d:
        delta = fitted_heading_rad(qe[~missing], qr[~missing]) if (~missing).any() else 0.0
    else:
        delta = -DECLINATION_RAD
    qc = quat_mul_np(np.repeat(_about_up(delta), len(qe), axis=0), qe)
    return {"error": float(angle_deg(qc, qr).mean()), "tilt": float(tilt_deg(qe, qr).mean())}


def run_studio(alg: str, seq: dict, params: KalmanParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(board → ENU quaternions, gyro-offset estimates °/s in board axes) of a studio filter on one sequence."""
    kw = {"params": params} if params is not None else {}
    est = make_estimator(alg, "Android", **kw)
    res = est.update_batch(seq["t_s"], seq["accel_g"], seq["gyro_dps"], seq["mag_ut"])
    return enu_quat_from_frame_np("Android", res.quat_wxyz), res.gyro_offset_dps


def run_vqf(seq: dict, cache: Path | None) -> dict[str, np.ndarray]:
    """VQF 9-D and 6-D (the package, default parameters, Ts = median gyro period), cached per sequence."""
    path = None if cache is None else cache / "vqf" / f"{seq['name']}.npz"
    if path is not None and path.exists():
        with np.load(path) as z:
            return {k: z[k] for k in VQF}
    from vqf import VQF as Vqf

    t = seq["t_s"]
    out = Vqf(float(np.median(np.diff(t)))).updateBatch(
        np.ascontiguousarray(np.radians(seq["gyro_dps"])), np.ascontiguousarray(seq["accel_g"] * G),
        np.ascontiguousarray(seq["mag_ut"]))
    res = {"vqf9d": out["quat9D"], "vqf6d": out["quat6D"]}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **res)
    return res


def evaluate(alg: str, seq: dict, params: KalmanParams | None = None, cache: Path | None = None) -> dict:
    """One filter's scores on one sequence (a VQF name reads the cache)."""
    q = run_vqf(seq, cache)[alg] if alg in VQF else run_studio(alg, seq, params)[0]
    return score(q, seq, alg in SIX_D)


def table(rows: dict[str, dict[str, dict]], algs: list[str]) -> str:
    """Markdown: per sequence, then the mean per area and carrying mode, of `error` (and tilt in brackets)."""
    names = list(next(iter(rows.values())))
    head = "| sequence | " + " | ".join(algs) + " |\n|---|" + "---:|" * len(algs) + "\n"
    lines = [f"| {n} | " + " | ".join(f"{rows[a][n]['error']:.2f} ({rows[a][n]['tilt']:.2f})" for a in algs) + " |"
             for n in names]
    groups: dict[str, list[str]] = {}
    for n in names:
        d = describe(n)
        for g in (f"mean {d['area']}", f"mean {d['area']}, {d['subject']}", f"mean {d['mode']}"):
            groups.setdefault(g, []).append(n)
    def rank(g: str) -> tuple:  # areas, then areas by subject, then carrying modes
        area = g.split()[1].rstrip(",") in ("clean", "disturbed")
        return (g.count(",") if area else 2, g)

    order = sorted(groups, key=rank)
    for g, ns in [(g, groups[g]) for g in order] + [("mean all", names)]:
        cells = [f"{np.mean([rows[a][n]['error'] for n in ns]):.2f} ({np.mean([rows[a][n]['tilt'] for n in ns]):.2f})"
                 for a in algs]
        lines.append(f"| **{g}** ({len(ns)}) | " + " | ".join(cells) + " |")
    return head + "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA))
    ap.add_argument("--cache", default="/tmp/tyrex_cache", help="unpacked data and VQF outputs")
    ap.add_argument("--algorithms", default="kalman9,kalman6")
    ap.add_argument("--sequences", default="", help="comma-separated names or substrings (default: all)")
    ap.add_argument("--set", action="append", help="KalmanParams override, name=value")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--cv", action="store_true", help="leave-one-subject-out tuning (benchmarks/phone_cv.py)")
    args, rest = ap.parse_known_args(argv)
    if args.cv:
        from benchmarks import phone_cv

        return phone_cv.main(["--tyrex", args.data, "--cache", args.cache] + rest)
    if rest:
        ap.error(f"unrecognized arguments: {' '.join(rest)}")
    cache = Path(args.cache)
    folder = unpack(Path(args.data), cache)
    names = sequence_names(folder)
    if args.sequences:
        keys = args.sequences.split(",")
        names = [n for n in names if any(k in n for k in keys)]
    params = replace(KalmanParams(), **{k: float(v) for k, v in (s.split("=", 1) for s in args.set)}) if args.set else None
    algs = [a for a in args.algorithms.split(",") if a] + list(VQF)
    rows: dict[str, dict[str, dict]] = {a: {} for a in algs}
    for n in names:
        seq = load_sequence(folder, n)
        for a in algs:
            rows[a][n] = evaluate(a, seq, params, cache)
    if args.json:
        print(json.dumps(rows))
    else:
        print("tyrex (Nexus 5), mean error in degrees (tilt-only in brackets); 9-D: declination, 6-D: one heading "
              "offset fitted over the window")
        print(table(rows, algs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
