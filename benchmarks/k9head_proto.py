"""Prototype (issue #26 goal 3): kalman6's attitude plus a VQF-like heading offset from the magnetometer, scored 9-D.

Not shipped. The output is q = Rz(δ)·q6: q6 is kalman6's own pose (board → ENU), δ a heading offset
about the world vertical that follows the magnetometer's heading in q6's frame through a first-order
step of time constant τ_mag (s) while the field is trusted, and holds otherwise. The magnetometer
never reaches kalman6's state (its gyro offset, its tilt): that is the difference from kalman9.

Trust ("gate"):
  * `k9`: kalman9's own decision per sample (`BatchResult.mag_status.disturbed`, its field reference);
  * `own`: |B| and dip (in q6's frame) against a reference low-passed over `ref_tau_s` while trusted;
    a field off by more than `norm_tol` (fraction) or `dip_tol_deg` is distrusted; a field steady within
    the same tolerances of itself for `new_field_s` while the board turns faster than 20 °/s becomes the
    reference; after `max_coast_s` distrusted, the heading is corrected anyway, `coast_slow` times slower.
  * `both`: `own` and `k9` must both trust it;
  * `none`: always trusted.
Coast: on kalman6's own gyro heading (δ holds), or (`coast_k9` 1) on kalman9's heading increments, the change
of the angle about the vertical between kalman9's and kalman6's pose: kalman9's offset about the vertical is
the one its magnetometer taught. `rate_tau_s` > 0 adds a heading-drift rate learnt while trusted and carried
while coasting. The results (all data and held out) are in docs/fusion.md ("sixth round").

Usage: python benchmarks/k9head_proto.py base      (runs kalman6 / kalman9 / VQF once, caches in /tmp/k9head)
       python benchmarks/k9head_proto.py sweep     (the heading filter over τ_mag and the gate, all data)
       python benchmarks/k9head_proto.py cv        (phone_cv's folds over the sweep's points, held out;
                                                    sweeps first when /tmp/k9head/scores.json is absent)
"""

from __future__ import annotations

import itertools
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import broad, phone_cv, tyrex  # noqa: E402
from studio.fusion.compiled import jit  # noqa: E402
from studio.fusion import make_estimator  # noqa: E402
from studio.fusion.frames import enu_quat_from_frame_np  # noqa: E402

OUT = Path("/tmp/k9head")
G = 9.80665


def _run(alg: str, t, acc_g, gyr_dps, mag_ut):
    est = make_estimator(alg, "Android")
    res = est.update_batch(t, acc_g, gyr_dps, mag_ut)
    q = enu_quat_from_frame_np("Android", res.quat_wxyz)
    dist = res.mag_status.disturbed if res.mag_status is not None else None
    return q, dist


def base() -> None:
    """kalman6, kalman9 (with its field decisions) and VQF 9D on every walk and trial, cached as npz."""
    OUT.mkdir(parents=True, exist_ok=True)
    folder = tyrex.unpack(tyrex.DEFAULT_DATA, Path("/tmp/tyrex_cache"))
    for n in tyrex.sequence_names(folder):
        p = OUT / f"tyrex_{n}.npz"
        if p.exists():
            continue
        s = tyrex.load_sequence(folder, n)
        q6, _ = _run("kalman6", s["t_s"], s["accel_g"], s["gyro_dps"], s["mag_ut"])
        q9, d9 = _run("kalman9", s["t_s"], s["accel_g"], s["gyro_dps"], s["mag_ut"])
        v = tyrex.run_vqf(s, Path("/tmp/tyrex_cache"))
        np.savez(p, t=s["t_s"], gyr=s["gyro_dps"], mag=s["mag_ut"], q6=q6, q9=q9, d9=d9, v9=v["vqf9d"])
        print("tyrex", n, flush=True)
    for f in sorted(phone_cv.DEFAULT_BROAD.glob("*.mat")):
        p = OUT / f"broad_{f.stem}.npz"
        if p.exists():
            continue
        tr = broad.load_trial(f)
        t = np.arange(len(tr["acc"])) / tr["fs"]
        gyr = np.degrees(tr["gyr"])
        q6, _ = _run("kalman6", t, tr["acc"] / G, gyr, tr["mag"])
        q9, d9 = _run("kalman9", t, tr["acc"] / G, gyr, tr["mag"])
        v9, _ = broad.run_reference("vqf9d", tr)
        np.savez(p, t=t, gyr=gyr, mag=tr["mag"], q6=q6, q9=q9, d9=d9, v9=v9)
        print("broad", f.stem, flush=True)


@jit
def _rotate(q, v):
    w, x, y, z = q
    vx, vy, vz = v
    # v' = q·v·q*, written out
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz, vz + w * tz + x * ty - y * tx)


@jit
def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@jit
def heading_offset(t, q6, mag, gyr_dps, d9, yaw96, tau_s, gate, norm_tol, dip_tol_deg, ref_tau_s, new_field_s,
                   max_coast_s, coast_slow, first_s, cur_tau_s, rate_tau_s, rate_max_dps, coast_decay, coast_k9,
                   coast_k9_after_s, coast_k9_only_k9_dist, init_mean):
    """δ (rad) per sample: gate 0 none, 1 kalman9's decision, 2 our own norm/dip gate, 3 both.

    cur_tau_s: the |B| and dip judged are low-passed over this (0 = the sample's own);
    rate_tau_s: > 0 adds a heading-drift rate r (rad/s, |r| ≤ rate_max_dps) learnt while trusted
    (δ' = r + e/τ, r' = e/rate_tau_s², e the heading disagreement) and carried while coasting."""
    n = len(t)
    out = np.full(n, np.nan)
    delta = 0.0
    started = False
    ref_b = 0.0
    ref_dip = 0.0
    cand_b = 0.0
    cand_dip = 0.0
    cand_s = 0.0
    coast_s = 0.0
    since_start = 0.0
    rate_lp = 0.0
    fitted_s = 0.0
    r = 0.0
    rmax = math.radians(rate_max_dps)
    cur_b = 0.0
    cur_dip = 0.0
    n_fit = 1.0
    dip_tol = math.radians(dip_tol_deg)
    for i in range(n):
        dt = t[i] - t[i - 1] if i > 0 else 0.0
        if dt < 0.0 or dt > 0.2:
            dt = 0.0
        if not np.isfinite(q6[i, 0]) or not np.isfinite(mag[i, 0]):
            out[i] = delta if started else np.nan
            continue
        g2 = gyr_dps[i, 0] ** 2 + gyr_dps[i, 1] ** 2 + gyr_dps[i, 2] ** 2
        a_r = 1.0 - math.exp(-dt / 0.5) if dt > 0 else 0.0
        rate_lp += a_r * (math.sqrt(g2) - rate_lp)
        mw = _rotate(q6[i], mag[i])
        bh = math.hypot(mw[0], mw[1])
        b = math.sqrt(bh * bh + mw[2] * mw[2])
        if b < 1e-6:
            out[i] = delta if started else np.nan
            continue
        dip = math.atan2(-mw[2], bh)
        if not started or cur_tau_s <= 0.0:
            cur_b = b
            cur_dip = dip
        else:
            a = 1.0 - math.exp(-dt / cur_tau_s)
            cur_b += a * (b - cur_b)
            cur_dip += a * (dip - cur_dip)
        b = cur_b
        dip = cur_dip
        meas = _wrap(0.5 * math.pi - math.atan2(mw[1], mw[0]))
        if not started:
            delta = meas
            started = True
            ref_b = b
            ref_dip = dip
            cand_b = b
            cand_dip = dip
            out[i] = delta
            continue
        since_start += dt
        trusted = True
        if gate == 1:
            trusted = d9[i] == 0.0
        elif gate == 2 or gate == 3:
            trusted = abs(b - ref_b) <= norm_tol * ref_b and abs(dip - ref_dip) <= dip_tol
            if trusted:
                a = 1.0 - math.exp(-dt / ref_tau_s)
                ref_b += a * (b - ref_b)
                ref_dip += a * (dip - ref_dip)
                fitted_s += dt
                cand_s = 0.0
                cand_b = b
                cand_dip = dip
            else:
                # a candidate field: steady within the tolerances of itself while the board turns
                if abs(b - cand_b) <= norm_tol * cand_b and abs(dip - cand_dip) <= dip_tol:
                    a = 1.0 - math.exp(-dt / 2.0)
                    cand_b += a * (b - cand_b)
                    cand_dip += a * (dip - cand_dip)
                    if rate_lp > 20.0:
                        cand_s += dt
                else:
                    cand_b = b
                    cand_dip = dip
                    cand_s = 0.0
                need = first_s if fitted_s < first_s else new_field_s
                if cand_s >= need:
                    ref_b = cand_b
                    ref_dip = cand_dip
                    cand_s = 0.0
                    trusted = True
            if gate == 3:
                trusted = trusted and d9[i] == 0.0  # both gates must trust the field
        tau = tau_s
        if trusted:
            # coast_decay 0: any trusted sample ends the coast; > 0: the coast's clock runs down that
            # many times faster than it ran up, so a flickering field still gets the slow correction
            coast_s = 0.0 if coast_decay <= 0.0 else max(coast_s - coast_decay * dt, 0.0)
        else:
            coast_s += dt
            if max_coast_s > 0.0 and coast_s > max_coast_s:
                tau = tau_s * coast_slow
                trusted = True
        if trusted and dt > 0.0:
            e = _wrap(meas - delta)
            k = 1.0 - math.exp(-dt / tau)
            if init_mean > 0.0:
                # the first readings are averaged (gain 1/n) until that gain falls to the time constant's,
                # so the start is not one walking sample's heading
                n_fit += 1.0
                k = max(k, 1.0 / n_fit)
            delta = _wrap(delta + k * e + r * dt)
            if rate_tau_s > 0.0:
                r = min(max(r + e * dt / (rate_tau_s * rate_tau_s), -rmax), rmax)
        elif dt > 0.0:
            delta = _wrap(delta + r * dt)
            if (coast_k9 > 0.0 and coast_s > coast_k9_after_s and i > 0 and np.isfinite(yaw96[i])
                    and np.isfinite(yaw96[i - 1]) and (coast_k9_only_k9_dist <= 0.0 or d9[i] != 0.0)):
                # coast (a share coast_k9 of the way) on kalman9's heading increments: its gyro offset,
                # which its magnetometer taught, where kalman6's only the tilt rows and the rests did
                delta = _wrap(delta + coast_k9 * _wrap(yaw96[i] - yaw96[i - 1]))
        out[i] = delta
    return out


def apply_delta(q6, delta):
    h = 0.5 * delta
    rz = np.column_stack([np.cos(h), np.zeros_like(h), np.zeros_like(h), np.sin(h)])
    w1, x1, y1, z1 = rz.T
    w2, x2, y2, z2 = q6.T
    return np.column_stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


GATE = {"none": 0, "k9": 1, "own": 2, "both": 3}
POINT_KEYS = ("tau_s", "gate", "norm_tol", "dip_tol_deg", "ref_tau_s", "new_field_s", "max_coast_s", "coast_slow",
              "first_s", "cur_tau_s", "rate_tau_s", "rate_max_dps", "coast_decay", "coast_k9", "coast_k9_after_s",
              "coast_k9_only_k9_dist", "init_mean")
DEFAULT_POINT = {"tau_s": 9.0, "gate": "own", "norm_tol": 0.1, "dip_tol_deg": 10.0, "ref_tau_s": 20.0,
                 "new_field_s": 20.0, "max_coast_s": 60.0, "coast_slow": 2.0, "first_s": 5.0, "cur_tau_s": 0.5,
                 "rate_tau_s": 0.0, "rate_max_dps": 0.5, "coast_decay": 0.0,
                 "coast_k9": 0.0, "coast_k9_after_s": 0.0,
                 "coast_k9_only_k9_dist": 0.0, "init_mean": 0.0}


def yaw_between(qa, qb) -> np.ndarray:
    """The angle (rad) about the world vertical of qa·qb⁻¹ (its swing-twist twist about z)."""
    w = qa[:, 0] * qb[:, 0] + np.sum(qa[:, 1:] * qb[:, 1:], axis=1)
    z = qa[:, 3] * qb[:, 0] - qa[:, 0] * qb[:, 3] + qa[:, 2] * qb[:, 1] - qa[:, 1] * qb[:, 2]
    return 2.0 * np.arctan2(z, w)


def offsets(z: dict, p: dict) -> np.ndarray:
    """δ (rad) per sample of the heading filter at point p on one recording's arrays z (t, q6, mag, gyr, d9, q9)."""
    return heading_offset(z["t"], np.ascontiguousarray(z["q6"]), np.ascontiguousarray(z["mag"]),
                          np.ascontiguousarray(z["gyr"]), np.nan_to_num(z["d9"], nan=1.0),
                          yaw_between(z["q9"], z["q6"]), float(p["tau_s"]), GATE[p["gate"]], float(p["norm_tol"]),
                          float(p["dip_tol_deg"]), float(p["ref_tau_s"]), float(p["new_field_s"]),
                          float(p["max_coast_s"]), float(p["coast_slow"]),
                          float(p["first_s"]), float(p["cur_tau_s"]), float(p["rate_tau_s"]), float(p["rate_max_dps"]),
                          float(p["coast_decay"]), float(p["coast_k9"]), float(p["coast_k9_after_s"]),
                          float(p["coast_k9_only_k9_dist"]), float(p["init_mean"]))


def run_point(z: dict, p: dict) -> np.ndarray:
    """The output q = Rz(δ)·q6 (board → ENU) at point p."""
    return apply_delta(z["q6"], np.nan_to_num(offsets(z, p)))


def load_all():
    folder = tyrex.unpack(tyrex.DEFAULT_DATA, Path("/tmp/tyrex_cache"))
    seqs = {n: tyrex.load_sequence(folder, n) for n in tyrex.sequence_names(folder)}
    trials = {f.stem: broad.load_trial(f) for f in sorted(phone_cv.DEFAULT_BROAD.glob("*.mat"))}
    zs = {("tyrex", n): dict(np.load(OUT / f"tyrex_{n}.npz")) for n in seqs}
    zs |= {("broad", n): dict(np.load(OUT / f"broad_{n}.npz")) for n in trials}
    return seqs, trials, zs


def score_q(kind, name, q, seqs, trials) -> float:
    if kind == "tyrex":
        return tyrex.score(q, seqs[name], six_d=False)["error"]
    tr = trials[name]
    return broad.errors(q, tr["quat"], tr["movement"], False)[0]


def grid() -> list[dict]:
    """τ_mag × the gate (kalman9's decision; our own at VQF's tolerances or tighter) × the coast (kalman6's own
    gyro heading, or kalman9's heading increments) × the drift rate (off, or learnt over 45 / 60 s) × the start
    (the first reading, or the first readings averaged), and the ungated filter as the floor."""
    pts = [DEFAULT_POINT | {"tau_s": tau, "gate": "none"} for tau in (9.0, 25.0)]
    for init, tau, coast, rate in itertools.product((0.0, 1.0), (9.0, 12.0, 15.0, 20.0), (0.0, 1.0), (0.0, 45.0, 60.0)):
        common = {"tau_s": tau, "coast_k9": coast, "rate_tau_s": rate, "init_mean": init}
        pts.append(DEFAULT_POINT | common | {"gate": "k9"})
        for nt, dip in ((0.1, 10.0), (0.07, 8.0)):
            pts.append(DEFAULT_POINT | common | {"norm_tol": nt, "dip_tol_deg": dip})
    return pts


def sweep(points: list[dict]) -> dict:
    seqs, trials, zs = load_all()
    scores = {"tyrex": {a: {} for a in ("k6head", "kalman9", "vqf9d")},
              "broad": {a: {} for a in ("k6head", "kalman9", "vqf9d")}, "grids": {"k6head": points}}
    for (kind, name), z in zs.items():
        scores[kind]["kalman9"][name] = [score_q(kind, name, z["q9"], seqs, trials)]
        scores[kind]["vqf9d"][name] = [score_q(kind, name, z["v9"], seqs, trials)]
        scores[kind]["k6head"][name] = [score_q(kind, name, run_point(z, p), seqs, trials) for p in points]
        print(kind, name, file=sys.stderr, flush=True)
    return scores


def summary(scores: dict, i: int, alg: str = "k6head") -> tuple[float, float, float]:
    ty = scores["tyrex"][alg]
    clean = np.mean([v[i] for n, v in ty.items() if "NoDist" in n])
    dist = np.mean([v[i] for n, v in ty.items() if "_Dist_" in n])
    br = np.mean([v[i] for v in scores["broad"][alg].values()])
    return float(clean), float(dist), float(br)


def cv(scores: dict, objective=None) -> dict:
    """phone_cv's folds (one tyrex subject, one BROAD family held out); each fold picks the grid point that
    minimises `objective(training tyrex names, training BROAD names)`, by default phone_cv's (relative to VQF 9D)."""
    phone_cv.VQF_OF["k6head"] = "vqf9d"  # phone_cv.objective reads the reference of a filter there (this process only)
    if objective is None:
        def objective(ty, br):
            return phone_cv.objective(scores, "k6head", ty, br)
    held: dict = {"tyrex": {}, "broad": {}}
    picks = []
    seqs = sorted(scores["tyrex"]["k6head"])
    trials = sorted(scores["broad"]["k6head"])
    for fold, ty, br in phone_cv.folds(scores, phone_cv.DEFAULT_BROAD):
        pick = int(np.argmin(objective([n for n in seqs if n not in ty], [n for n in trials if n not in br])))
        picks.append({"fold": fold, "pick": scores["grids"]["k6head"][pick]})
        for kind, names in (("tyrex", ty), ("broad", br)):
            for n in names:
                held[kind][n] = {"k6head": scores[kind]["k6head"][n][pick], "vqf9d": scores[kind]["vqf9d"][n][0],
                                 "kalman9": scores[kind]["kalman9"][n][0]}
    return {"held_out": held, "picks": picks}


def fmt(p: dict) -> str:
    return ", ".join(f"{k}={p[k]}" for k in POINT_KEYS if p[k] != DEFAULT_POINT[k] or k in ("tau_s", "gate"))


def main(argv: list[str]) -> int:
    cmd = argv[0] if argv else "sweep"
    if cmd == "base":
        base()
        return 0
    path = OUT / "scores.json"
    if cmd == "sweep" or not path.exists():
        scores = sweep(grid())
        path.write_text(json.dumps(scores))
    scores = json.loads(path.read_text())
    print("all data: clean / disturbed / BROAD (°)")
    print("VQF 9D  %.2f / %.2f / %.2f" % summary(scores, 0, "vqf9d"))
    print("kalman9 %.2f / %.2f / %.2f" % summary(scores, 0, "kalman9"))
    for i, p in enumerate(scores["grids"]["k6head"]):
        print("%.2f / %.2f / %.2f  %s" % (summary(scores, i) + (fmt(p),)))
    if cmd == "cv":
        rep = cv(scores)
        h = rep["held_out"]
        for alg in ("k6head", "kalman9", "vqf9d"):
            c = np.mean([v[alg] for n, v in h["tyrex"].items() if "NoDist" in n])
            d = np.mean([v[alg] for n, v in h["tyrex"].items() if "_Dist_" in n])
            b = np.mean([v[alg] for v in h["broad"].values()])
            print(f"held out {alg}: clean {c:.2f}, disturbed {d:.2f}, BROAD {b:.2f}")
            for s in ("Guillaume", "Jakob"):
                c = np.mean([v[alg] for n, v in h["tyrex"].items() if "NoDist" in n and n.startswith(s)])
                d = np.mean([v[alg] for n, v in h["tyrex"].items() if "_Dist_" in n and n.startswith(s)])
                print(f"   {s}: clean {c:.2f}, disturbed {d:.2f}")
        for p in rep["picks"]:
            print(p["fold"], ":", fmt(p["pick"]))
        (OUT / "cv.json").write_text(json.dumps(rep))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
