"""Prototype (issue #26 goal 3): a fixed-time-constant tilt stage at the output of kalman6 / kalman9, heading kept.

Not shipped. The filter runs exactly as shipped (its state, its offset learning, its heading); the stage
only reads its outputs, sample by sample, and feeds nothing back:

  * q_g: a strapdown quaternion (board → world) integrating the gyro minus the filter's own offset
    estimate of that sample (`BatchResult.gyro_offset_dps`), the "quasi-inertial" frame;
  * the accelerometer rotated into q_g's frame and low-passed there (first order, `lpf_s`), so that the
    low-pass sees gravity standing still while the board turns;
  * q_c: an inclination correction (world frame, about horizontal axes only) that turns the low-passed
    vector, seen through q_c, toward the world vertical by 1 − exp(−dt/τ) of the angle per sample: a
    first-order relaxation of the inclination with the fixed time constant τ = `tau_acc_s`;
  * q_t = q_c ⊗ q_g, and the output q_out = twist_z(q_f ⊗ q_t⁻¹) ⊗ q_t: q_f (the filter's pose) and q_out
    differ by a rotation about a horizontal axis only, so q_out has the filter's heading and q_t's
    inclination.
The idea (a fixed τ ≈ 3 s and a ≈ 3 s low-pass in a quasi-inertial frame) is VQF's (D. Laidig, T. Seel,
"VQF: Highly accurate IMU orientation estimation with bias estimation and magnetic disturbance
rejection", Information Fusion 91, 2023); the code is ours. Results: docs/fusion.md ("An output tilt stage").

Usage: python benchmarks/k6out_proto.py base   (kalman6 / kalman9 / VQF once per recording, cached in /tmp/k6out)
       python benchmarks/k6out_proto.py sweep  (the stage over GRID, all data; base first if needed)
       python benchmarks/k6out_proto.py cv     (phone_cv's folds and objective over GRID, held out)
       python benchmarks/k6out_proto.py explore | explore-cv   (the same over EXPLORE, the points beyond GRID)
The cache is not keyed by the code (unlike phone_cv's): remove /tmp/k6out after a change under studio/fusion.
"""

from __future__ import annotations

import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import broad, phone_cv, tyrex  # noqa: E402
from studio.fusion import make_estimator  # noqa: E402
from studio.fusion.compiled import jit  # noqa: E402
from studio.fusion.frames import enu_quat_from_frame_np  # noqa: E402
from studio.rotations import quat_conj_np, quat_mul_np  # noqa: E402

OUT = Path("/tmp/k6out")
TYREX_CACHE = Path("/tmp/tyrex_cache")
G = 9.80665
TAU_ACC_S = (1.5, 2.0, 3.0, 4.0)
"""The stage's inclination time constants tried (s); VQF's is 3 s."""
LPF_S = (1.5, 3.0)
"""The accelerometer low-pass time constants tried (s, in the quasi-inertial frame); VQF's is 3 s."""
GRID: list[dict[str, float]] = [{}] + [{"tau_acc_s": a, "lpf_s": f} for a in TAU_ACC_S for f in LPF_S]
"""Candidates per filter: {} is the shipped filter without the stage; the others the stage at (τ, low-pass)."""
EXPLORE: list[dict[str, float]] = [{}] + [
    {"tau_acc_s": a, "lpf_s": f, "lpf_sections": 2} for a in (1.5, 2.0, 3.0, 4.0) for f in (1.5, 3.0)] + [
    {"tau_acc_s": a, "lpf_s": f} for a, f in ((1.0, 1.0), (1.5, 1.0), (1.0, 1.5))] + [
    {"tau_acc_s": a, "lpf_s": 1.5, "int_tau_s": ti, "int_max_dps": 1.0} for a in (1.5, 2.0) for ti in (5.0, 10.0, 20.0)]
"""Beyond the task's grid (`explore`, not held out unless `explore-cv`): shorter time constants, and the stage
learning an offset of its own across the vertical (int_tau_s), and the two-section low-pass."""
FILTERS = {"kalman6": ("q6", "b6", "vqf6d"), "kalman9": ("q9", "b9", "vqf9d")}
"""Filter → (its pose, its offset estimate in the cache, the VQF it is scored against)."""


@jit
def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


@jit
def _qrot(q, v):
    """q·v·q* (v a 3-vector), the rotation matrix of unit q applied to v."""
    w, x, y, z = q
    v0, v1, v2 = v
    return ((1 - 2 * (y * y + z * z)) * v0 + 2 * (x * y - w * z) * v1 + 2 * (x * z + w * y) * v2,
            2 * (x * y + w * z) * v0 + (1 - 2 * (x * x + z * z)) * v1 + 2 * (y * z - w * x) * v2,
            2 * (x * z - w * y) * v0 + 2 * (y * z + w * x) * v1 + (1 - 2 * (x * x + y * y)) * v2)


@jit
def _qexp(rx, ry, rz):
    """The unit quaternion of rotation vector (rx, ry, rz) in rad."""
    a = math.sqrt(rx * rx + ry * ry + rz * rz)
    if a < 1e-12:
        return (1.0, 0.5 * rx, 0.5 * ry, 0.5 * rz)
    s = math.sin(0.5 * a) / a
    return (math.cos(0.5 * a), s * rx, s * ry, s * rz)


@jit
def _qnorm(q):
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return (w / n, x / n, y / n, z / n)


@jit
def _put(out, i, q):
    out[i, 0], out[i, 1], out[i, 2], out[i, 3] = q[0], q[1], q[2], q[3]


@jit
def tilt_stage(t_s, acc_g, gyr_dps, offset_dps, q_init, tau_acc_s, lpf_s, int_tau_s=0.0, int_max_dps=1.0,
               lpf_sections=1):
    """q_t (n, 4), board → world (z up): the stage's pose, its inclination relaxed toward the low-passed
    accelerometer with time constant tau_acc_s (s); lpf_s (s) the low-pass in the quasi-inertial frame.
    q_init (4,): the starting pose (its heading is irrelevant). A sample with a non-finite offset uses 0.
    int_tau_s > 0 (exploration, not in GRID): the stage also learns a gyro offset of its own across the
    vertical, the integral of its inclination error (rate error / int_tau_s², a second-order loop),
    |offset| ≤ int_max_dps; it only turns the stage's own frame (never the filter's).
    lpf_sections 2 (exploration): the low-pass is two first-order sections of lpf_s / 2 each (the same
    delay at low frequency, a steeper roll-off: a 1 Hz arm swing attenuated 23× instead of 9.5× at 1.5 s)."""
    n = len(t_s)
    out = np.empty((n, 4))
    qg = _qnorm((q_init[0], q_init[1], q_init[2], q_init[3]))
    qc = (1.0, 0.0, 0.0, 0.0)
    lp = _qrot(qg, (acc_g[0, 0], acc_g[0, 1], acc_g[0, 2]))
    lp1 = lp
    _put(out, 0, qg)
    d2r = math.pi / 180.0
    e0 = e1 = e2 = 0.0  # the stage's own offset (rad/s, board axes)
    for i in range(1, n):
        dt = t_s[i] - t_s[i - 1]
        if dt <= 0.0 or not np.isfinite(dt):
            out[i, :] = out[i - 1, :]
            continue
        b0, b1, b2 = offset_dps[i, 0], offset_dps[i, 1], offset_dps[i, 2]
        if not (np.isfinite(b0) and np.isfinite(b1) and np.isfinite(b2)):
            b0 = b1 = b2 = 0.0
        w0 = ((gyr_dps[i, 0] - b0) * d2r - e0) * dt
        w1 = ((gyr_dps[i, 1] - b1) * d2r - e1) * dt
        w2 = ((gyr_dps[i, 2] - b2) * d2r - e2) * dt
        qg = _qnorm(_qmul(qg, _qexp(w0, w1, w2)))
        a = _qrot(qg, (acc_g[i, 0], acc_g[i, 1], acc_g[i, 2]))
        if lpf_sections == 2:
            k = 1.0 - math.exp(-2.0 * dt / lpf_s)
            lp1 = (lp1[0] + k * (a[0] - lp1[0]), lp1[1] + k * (a[1] - lp1[1]), lp1[2] + k * (a[2] - lp1[2]))
            a = lp1
        else:
            k = 1.0 - math.exp(-dt / lpf_s)
        lp = (lp[0] + k * (a[0] - lp[0]), lp[1] + k * (a[1] - lp[1]), lp[2] + k * (a[2] - lp[2]))
        v = _qrot(qc, lp)
        # axis v × z (horizontal), angle between v and the vertical
        cx, cy = v[1], -v[0]
        s = math.sqrt(cx * cx + cy * cy)
        if s > 1e-12:
            full = math.atan2(s, v[2])
            ang = full * (1.0 - math.exp(-dt / tau_acc_s))
            qc = _qnorm(_qmul(_qexp(cx / s * ang, cy / s * ang, 0.0), qc))
            if int_tau_s > 0.0:
                # the correction turns the world by +c; an offset left in the gyro turns it the other way
                qt = _qmul(qc, qg)
                c = _qrot((qt[0], -qt[1], -qt[2], -qt[3]), (cx / s * full, cy / s * full, 0.0))
                g = dt / (int_tau_s * int_tau_s)
                e0, e1, e2 = e0 - g * c[0], e1 - g * c[1], e2 - g * c[2]
                m = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
                lim = int_max_dps * d2r
                if m > lim:
                    e0, e1, e2 = e0 * lim / m, e1 * lim / m, e2 * lim / m
        _put(out, i, _qnorm(_qmul(qc, qg)))
    return out


def initial_pose(acc_g: np.ndarray) -> np.ndarray:
    """The pose (w, x, y, z) whose vertical is the first accelerometer sample's (shortest arc, no heading)."""
    a = acc_g[0] / np.linalg.norm(acc_g[0])
    # rotation taking a (body) to z (world): axis a × z, cos = a_z
    w = 1.0 + a[2]
    q = np.array([w, a[1], -a[0], 0.0]) if w > 1e-9 else np.array([0.0, 1.0, 0.0, 0.0])
    return q / np.linalg.norm(q)


def heading_onto(q_head: np.ndarray, q_tilt: np.ndarray) -> np.ndarray:
    """(n, 4): q_tilt turned about the world vertical by the twist of q_head ⊗ q_tilt⁻¹, so that the result
    has q_tilt's inclination and q_head's heading (the two differ by a rotation about a horizontal axis)."""
    r = quat_mul_np(q_head, quat_conj_np(q_tilt))
    tw = np.column_stack([r[:, 0], np.zeros(len(r)), np.zeros(len(r)), r[:, 3]])
    n = np.linalg.norm(tw, axis=1, keepdims=True)
    tw = np.where(n > 1e-9, tw / np.where(n > 1e-9, n, 1.0), (1.0, 0.0, 0.0, 0.0))
    return quat_mul_np(tw, q_tilt)


def stage_output(t_s, acc_g, gyr_dps, offset_dps, q_filter, tau_acc_s: float, lpf_s: float,
                 q_init: np.ndarray | None = None, int_tau_s: float = 0.0, int_max_dps: float = 1.0,
                 lpf_sections: int = 1) -> np.ndarray:
    """The output pose q_out (n, 4) of the stage behind a filter whose poses are q_filter (board → world)."""
    q0 = initial_pose(acc_g) if q_init is None else np.asarray(q_init, dtype=float)
    q_t = tilt_stage(np.ascontiguousarray(t_s, dtype=float), np.ascontiguousarray(acc_g, dtype=float),
                     np.ascontiguousarray(gyr_dps, dtype=float), np.ascontiguousarray(offset_dps, dtype=float),
                     q0, float(tau_acc_s), float(lpf_s), float(int_tau_s), float(int_max_dps), int(lpf_sections))
    q = heading_onto(np.nan_to_num(q_filter), q_t)
    bad = ~np.isfinite(q_filter).all(axis=1)
    q[bad] = np.nan
    return q


def _run(alg: str, t, acc_g, gyr_dps, mag_ut):
    res = make_estimator(alg, "Android").update_batch(t, acc_g, gyr_dps, mag_ut)
    return enu_quat_from_frame_np("Android", res.quat_wxyz), np.asarray(res.gyro_offset_dps, dtype=float)


def _base_one(job) -> str:
    kind, name = job
    p = OUT / f"{kind}_{name}.npz"
    if p.exists():
        return str(p)
    if kind == "tyrex":
        s = tyrex.load_sequence(tyrex.unpack(tyrex.DEFAULT_DATA, TYREX_CACHE), name)
        t, acc, gyr, mag = s["t_s"], s["accel_g"], s["gyro_dps"], s["mag_ut"]
        v = tyrex.run_vqf(s, TYREX_CACHE)
        v6, v9 = v["vqf6d"], v["vqf9d"]
    else:
        tr = broad.load_trial(phone_cv.DEFAULT_BROAD / f"{name}.mat")
        t = np.arange(len(tr["acc"])) / tr["fs"]
        acc, gyr, mag = tr["acc"] / G, np.degrees(tr["gyr"]), tr["mag"]
        v6, _ = broad.run_reference("vqf6d", tr)
        v9, _ = broad.run_reference("vqf9d", tr)
    q6, b6 = _run("kalman6", t, acc, gyr, mag)
    q9, b9 = _run("kalman9", t, acc, gyr, mag)
    np.savez(p, t=t, acc=acc, gyr=gyr, q6=q6, b6=b6, q9=q9, b9=b9, v6=v6, v9=v9)
    return str(p)


def base(workers: int = 2) -> None:
    """kalman6 and kalman9 as shipped (pose and offset per sample) and VQF 6D / 9D on every walk and trial."""
    OUT.mkdir(parents=True, exist_ok=True)
    folder = tyrex.unpack(tyrex.DEFAULT_DATA, TYREX_CACHE)
    names = tyrex.sequence_names(folder)
    for n in names:  # VQF's outputs once, here, before the workers read the cache
        tyrex.run_vqf(tyrex.load_sequence(folder, n), TYREX_CACHE)
    jobs = [("tyrex", n) for n in names] + [("broad", f.stem) for f in sorted(phone_cv.DEFAULT_BROAD.glob("*.mat"))]
    with ProcessPoolExecutor(workers) as ex:
        for p in ex.map(_base_one, jobs):
            print("base", p, file=sys.stderr, flush=True)


def cached_walks():
    """(name, sequence, base's cached arrays) for every tyrex walk, in order; `base` must have run."""
    folder = tyrex.unpack(tyrex.DEFAULT_DATA, TYREX_CACHE)
    for name in tyrex.sequence_names(folder):
        yield name, tyrex.load_sequence(folder, name), dict(np.load(OUT / f"tyrex_{name}.npz"))


def heading_deg(q_est: np.ndarray, seq: dict) -> float:
    """The heading part (°) of a 6-D pose's tyrex error after its fitted offset: mean 2·atan|z/w| of q·q_ref⁻¹."""
    q_ref, ok, _ = tyrex.reference_at(seq)
    qe, qr = np.nan_to_num(q_est[ok]), q_ref[ok]
    d = tyrex.fitted_heading_rad(qe, qr)
    qc = quat_mul_np(np.repeat(tyrex._about_up(d), len(qe), axis=0), qe)
    e = quat_mul_np(qc, quat_conj_np(qr))
    return float(np.degrees(np.mean(2.0 * np.arctan(np.abs(e[:, 3] / np.where(e[:, 0] == 0, 1e-12, e[:, 0]))))))


def _score(kind: str, name: str, q: np.ndarray, six_d: bool, ctx) -> dict:
    if kind == "tyrex":
        s = ctx[name]
        out = tyrex.score(q, s, six_d)
        if six_d:
            out["heading"] = heading_deg(q, s)
        return out
    tr = ctx[name]
    tot, head, incl = broad.errors(q, tr["quat"], tr["movement"], six_d)
    return {"error": tot, "tilt": incl, "heading": head}


def _point_q(z, filt: str, p: dict) -> np.ndarray:
    qk, bk, _ = FILTERS[filt]
    if not p:
        return z[qk]
    return stage_output(z["t"], z["acc"], z["gyr"], z[bk], z[qk], p["tau_acc_s"], p["lpf_s"],
                        int_tau_s=p.get("int_tau_s", 0.0), int_max_dps=p.get("int_max_dps", 1.0),
                        lpf_sections=int(p.get("lpf_sections", 1)))


def _sweep_one(job):
    kind, name, grid = job
    z = dict(np.load(OUT / f"{kind}_{name}.npz"))
    if kind == "tyrex":
        ctx = {name: tyrex.load_sequence(tyrex.unpack(tyrex.DEFAULT_DATA, TYREX_CACHE), name)}
    else:
        tr = broad.load_trial(phone_cv.DEFAULT_BROAD / f"{name}.mat")
        ctx = {name: {"quat": tr["quat"], "movement": tr["movement"]}}
    res = {}
    for filt, (_, _, ref) in FILTERS.items():
        six = filt == "kalman6"
        res[filt] = [_score(kind, name, _point_q(z, filt, p), six, ctx) for p in grid]
        res[ref] = [_score(kind, name, z["v6" if six else "v9"], six, ctx)]
    return kind, name, res


def sweep(grid: list[dict], workers: int = 2) -> dict:
    """Every grid point's scores (error, tilt, heading) on every walk and trial, both filters, VQF beside."""
    folder = tyrex.unpack(tyrex.DEFAULT_DATA, TYREX_CACHE)
    jobs = [("tyrex", n, grid) for n in tyrex.sequence_names(folder)]
    jobs += [("broad", f.stem, grid) for f in sorted(phone_cv.DEFAULT_BROAD.glob("*.mat"))]
    algs = list(FILTERS) + [r for _, _, r in FILTERS.values()]
    detail: dict = {k: {a: {} for a in algs} for k in ("tyrex", "broad")}
    with ProcessPoolExecutor(workers) as ex:
        for kind, name, res in ex.map(_sweep_one, jobs):
            for a, v in res.items():
                detail[kind][a][name] = v
            print("sweep", kind, name, file=sys.stderr, flush=True)
    return detail


def as_scores(detail: dict, grid: list[dict]) -> dict:
    """phone_cv's layout ({set: {alg: {name: [error per point]}}, grids}) of the sweep's details."""
    out = {k: {a: {n: [s["error"] for s in v] for n, v in d.items()} for a, d in detail[k].items()}
           for k in ("tyrex", "broad")}
    out["grids"] = {f: grid for f in FILTERS}
    return out


def fmt(p: dict) -> str:
    if not p:
        return "shipped (no stage)"
    own = f", own offset τ_i {p['int_tau_s']:g} s" if p.get("int_tau_s") else ""
    own += ", 2 sections" if p.get("lpf_sections", 1) == 2 else ""
    return f"stage τ {p['tau_acc_s']:g} s, low-pass {p['lpf_s']:g} s{own}"


def _means(detail: dict, alg: str, i: int, key: str, kind: str, sel) -> float:
    return float(np.mean([v[i][key] for n, v in detail[kind][alg].items() if sel(n)]))


def report_all(detail: dict, grid: list[dict]) -> str:
    """Markdown: all data, each candidate's clean / disturbed (error / tilt / heading) and BROAD, VQF beside."""
    clean = lambda n: "_NoDist_" in n  # noqa: E731
    dist = lambda n: "_Dist_" in n  # noqa: E731
    lines = []
    for filt, (_, _, ref) in FILTERS.items():
        six = filt == "kalman6"
        keys = ("error", "tilt", "heading") if six else ("error", "tilt")
        lines += [f"\n{filt} (all data; tyrex {' / '.join(keys)}, BROAD total RMSE), °",
                  "| candidate | clean | disturbed | BROAD |", "|---|---|---|---|"]
        rows = [(fmt(p), filt, i) for i, p in enumerate(grid)] + [(ref, ref, 0)]
        for label, a, i in rows:
            cells = [" / ".join(f"{_means(detail, a, i, k, 'tyrex', sel):.2f}" for k in keys) for sel in (clean, dist)]
            cells.append(f"{_means(detail, a, i, 'error', 'broad', lambda n: True):.3f}")
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def per_walk(detail: dict, grid: list[dict], i: int) -> str:
    """Markdown: kalman6 shipped, kalman6 with the stage at grid point i, VQF 6D per walk (error / tilt / heading)."""
    lines = [f"| walk | kalman6 shipped | kalman6 + {fmt(grid[i])} | VQF 6D |", "|---|---:|---:|---:|"]
    for n in sorted(detail["tyrex"]["kalman6"]):
        cells = [detail["tyrex"]["kalman6"][n][0], detail["tyrex"]["kalman6"][n][i], detail["tyrex"]["vqf6d"][n][0]]
        lines.append(f"| {n} | " + " | ".join(" / ".join(f"{c[k]:.2f}" for k in ("error", "tilt", "heading"))
                                                for c in cells) + " |")
    return "\n".join(lines) + "\n"


def held_out(scores: dict) -> str:
    """phone_cv's folds and objective over GRID per filter: held-out clean / disturbed / BROAD, by subject, picks."""
    lines = []
    for filt, (_, _, ref) in FILTERS.items():
        rep = phone_cv.cross_validate(scores, phone_cv.DEFAULT_BROAD, filt)
        h = rep["held_out"]
        for a in (filt, ref):
            c = np.mean([v[a] for n, v in h["tyrex"].items() if "_NoDist_" in n])
            d = np.mean([v[a] for n, v in h["tyrex"].items() if "_Dist_" in n])
            b = np.mean([v[a] for v in h["broad"].values()])
            lines.append(f"held out {a}{' (stage chosen in the folds)' if a == filt else ''}: "
                         f"clean {c:.2f}, disturbed {d:.2f}, BROAD {b:.3f}")
            for s in ("Guillaume", "Jakob"):
                c = np.mean([v[a] for n, v in h["tyrex"].items() if "_NoDist_" in n and n.startswith(s)])
                d = np.mean([v[a] for n, v in h["tyrex"].items() if "_Dist_" in n and n.startswith(s)])
                lines.append(f"    {s}: clean {c:.2f}, disturbed {d:.2f}")
        lines += [f"  {p['fold']}: {fmt(p['pick'])}" for p in rep["picks"]]
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    cmd = argv[0] if argv else "sweep"
    if cmd == "base" or not any(OUT.glob("*.npz")):
        base()
        if cmd == "base":
            return 0
    explore = cmd.startswith("explore")
    grid = EXPLORE if explore else GRID
    path = OUT / ("detail_explore.json" if explore else "detail.json")
    detail = json.loads(path.read_text()) if path.exists() else {}
    if cmd in ("sweep", "explore") or detail.get("grid") != grid:  # a saved sweep of another grid is redone
        detail = sweep(grid) | {"grid": grid}
        path.write_text(json.dumps(detail))
    print(report_all(detail, grid))
    if cmd in ("cv", "explore-cv"):
        scores = as_scores(detail, grid)
        print(held_out(scores))
        rep = phone_cv.cross_validate(scores, phone_cv.DEFAULT_BROAD, "kalman6")
        picks = [grid.index(p["pick"]) for p in rep["picks"]]
        shown = max(set(picks), key=picks.count)  # kalman6's most frequent pick
    else:
        shown = 1 + int(np.argmin([np.mean([v[i]["error"] for v in detail["tyrex"]["kalman6"].values()])
                                   for i in range(1, len(grid))]))
    print(per_walk(detail, grid, shown))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
