"""Prototype (issue #26 goal 3): kalman9 on Android's calibrated field refined by the studio's live calibration.

Not shipped. The lead tested: kalman9 loses the clean walks to false magnetic-disturbance alarms, and a
swinging phone's |B| and dip move with the residual Android's hard-iron estimate leaves (a body-fixed
offset makes |B| depend on the orientation). The studio's live pass (`studio.calibration.live_pass`, the
gyro's hard-iron estimate until the page's fit is ready) estimates that residual V from the readings as
they arrive; here it runs on the protocol's input (raw magnetometer minus Android's estimate), so V is a
correction of Android's estimate, and kalman9 gets mag − V.

Grid (`grid()`), every point a setting the studio could ship:
  * `refine`: "android" (no refinement: shipped kalman9), or the live pass with the gyro estimator's memory
    `memory_s` 30 / 60 / 120 s;
  * `relock`: where kalman9 re-locks to the field: "pass" (the live pass's own re-locks: when the estimate is
    first usable, and `SettledRelock`'s), "settled" (only the second: the input is already calibrated, so
    the first lock's jump is small), "none", and "early30" / "early15" / "settled30" (those of "pass" /
    "settled" within the first 30 / 15 s of the recording);
  * `refine` "guard-W-M": the live pass's field only where `guarded_field`'s sphere test passes (window W s,
    margin M), Android's elsewhere, and no re-lock where it is not in use;
  * kalman9's field gate: the shipped (10 %, 10°) or tight (7 %, 8°), both at the shipped defaults otherwise.
Step 2 (`head_points()`, "k9headcal"): benchmarks/k9head_proto.py's heading filter (kalman6's attitude + a
heading offset), its grid with the averaged start, on each guarded field (`HEAD_FIELDS`; kalman9's decisions
and heading increments from its run on the same field).
Held out: phone_cv.cross_validate's folds and objective, then the same folds under the sixth round's other
objectives (docs/experiments/k9head/objectives.py: the mean and the worst of the three training ratios).
The results are in docs/fusion.md ("seventh round").

Usage: python benchmarks/k9cal_proto.py base   (live passes and kalman9 runs, cached in /tmp/k9cal; needs
                                                 `python benchmarks/k9head_proto.py base` for kalman6's poses)
       python benchmarks/k9cal_proto.py sweep  (scores every point, /tmp/k9cal/scores.json, then the report)
       python benchmarks/k9cal_proto.py cv     (the report from the saved scores: all-data means, held out,
                                                 by subject, the picks)
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import broad, k9head_proto, phone_cv, tyrex  # noqa: E402
from studio.calibration.gyro_hard_iron import GyroHardIronParams  # noqa: E402
from studio.calibration.live_pass import live_calibration_pass, page_pass  # noqa: E402
from studio.fusion import KalmanParams, make_estimator  # noqa: E402
from studio.fusion.frames import enu_quat_from_frame_np  # noqa: E402

OUT = Path("/tmp/k9cal")
G = 9.80665
MEMORY_S = (30.0, 60.0, 120.0)
"""The gyro hard-iron estimator's memory (s) tried; 60 s is the shipped `GyroHardIronParams.memory_s`."""
GATES = {"shipped": {}, "tight": {"mag_norm_tol": 0.07, "mag_dip_tol_deg": 8.0}}
"""kalman9's field gate (KalmanParams overrides): the shipped (10 %, 10°) and the tight one k9head found best
on the disturbed walks (7 %, 8°), which the residual is thought to trip on clean walks."""


def grid() -> list[dict]:
    """The refinement × re-lock × gate points; the unrefined filter with each gate; and, as the control that
    tells the calibration's gain from the re-locks', the unrefined field with the live pass's early re-locks."""
    pts = [{"refine": "android", "memory_s": 0.0, "relock": "none", "gate": g} for g in GATES]
    for m in MEMORY_S:
        for r in ("pass", "settled", "none"):
            for g in GATES:
                pts.append({"refine": "live", "memory_s": m, "relock": r, "gate": g})
    for r in EARLY:
        pts.append({"refine": "live", "memory_s": 60.0, "relock": r, "gate": "shipped"})
        pts.append({"refine": "android", "memory_s": 60.0, "relock": r, "gate": "shipped"})
    pts.append({"refine": "live", "memory_s": 60.0, "relock": "settled30", "gate": "shipped"})
    for w, margin in GUARDS:
        for r in ("none", "early30", "settled30"):
            pts.append({"refine": f"guard-{w:g}-{margin:g}", "memory_s": 60.0, "relock": r, "gate": "shipped"})
    return pts


GUARDS = ((10.0, 0.0), (10.0, 0.2), (30.0, 0.0), (30.0, 0.2))
"""(window_s, margin) of `guarded_field` tried: the sphere test's window and how much rounder the field must get."""


def guarded_field(t_s: np.ndarray, mag_ut: np.ndarray, refined_ut: np.ndarray, window_s: float, margin: float,
                  step_s: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """(field, whether the refinement is in use per row): the refined field where the sphere test passes,
    the input elsewhere. The test, every step_s (s) on the readings of the last window_s (causal): the
    relative spread (std / mean) of |m − V|, V the refinement in use now, must be below (1 − margin) times
    that of |m|. A body-fixed residual V makes |m| vary with the attitude and |m − V| not; a field that
    changes with the place (a building) or a wrong V leaves |m − V| no rounder, and then Android's field is
    kept (BROAD's attached magnet: a V 40 µT off for 30 s after the magnet moved)."""
    v = mag_ut - refined_ut
    have = np.isfinite(v).all(axis=1) & np.isfinite(mag_ut).all(axis=1)
    use = np.zeros(len(t_s), bool)
    rows = np.flatnonzero(have)
    if len(rows) == 0:
        return mag_ut.copy(), use
    state, next_t = False, t_s[rows[0]]
    lo = 0
    for k, i in enumerate(rows):
        if t_s[i] >= next_t:
            next_t = t_s[i] + step_s
            while t_s[rows[lo]] < t_s[i] - window_s:
                lo += 1
            w = mag_ut[rows[lo:k + 1]]
            if k + 1 - lo >= 10 and np.linalg.norm(v[i]) > 0.0:
                a, b = np.linalg.norm(w, axis=1), np.linalg.norm(w - v[i], axis=1)
                state = bool(b.std() / b.mean() < (1.0 - margin) * a.std() / a.mean())
            else:
                state = False
        use[i] = state
    # rows without a reading keep the decision of the last reading
    last = np.maximum.accumulate(np.where(have, np.arange(len(t_s)), -1))
    use = np.where(last >= 0, use[np.clip(last, 0, None)], False)
    return np.where(use[:, None], refined_ut, mag_ut), use


EARLY = ("early15", "early30")
"""Re-lock modes that keep only the live pass's re-locks within 15 / 30 s of the recording's start (the start's
convergence; "settled30": the same without the first, which on a calibrated input is a small jump): later,
kalman9's own field reference follows a change of a few µT, and a re-lock takes the heading from one
period's eCompass (BROAD's re-locks come 37–137 s in, during the rig's motion)."""


def key(p: dict) -> str:
    """A grid point's name in the cache."""
    return f"{p['refine']}-{p['memory_s']:g}-{p['relock']}-{p['gate']}"


def refined_field(t_s, accel_g, gyro_dps, mag_ut, memory_s: float, page=None):
    """(field the fusion gets (N, 3), the live pass's re-lock rows, the pass): mag_ut minus the gyro's
    hard-iron estimate of its residual (the studio's live pass at the estimator's memory memory_s)."""
    live = live_calibration_pass(t_s, accel_g, mag_ut, gyro_dps=gyro_dps,
                                 gyro=replace(GyroHardIronParams(), memory_s=memory_s), page=page)
    return live.mag_ut, live.relock_rows, live


def relocks(rows: np.ndarray, mode: str, t_s: np.ndarray | None = None) -> np.ndarray:
    """The re-lock rows kalman9 gets: all of the pass's, all but the first, none, or ("earlyN") those within
    N s of the first row's time t_s[0]."""
    rows = np.asarray(rows, int)
    if mode.startswith("early"):
        return rows[t_s[rows] - t_s[0] <= float(mode[5:])]
    if mode.startswith("settled") and mode != "settled":  # "settledN": all but the first, within N s
        rows = rows[1:]
        return rows[t_s[rows] - t_s[0] <= float(mode[7:])]
    return {"pass": rows, "settled": rows[1:], "none": rows[:0]}[mode]


def run_kalman9(t, acc_g, gyr_dps, mag_ut, gate: str, relock_rows=None):
    """(board → ENU quaternions, kalman9's per-row disturbed decision) at a `GATES` gate."""
    est = make_estimator("kalman9", "Android", params=replace(KalmanParams(), **GATES[gate]))
    res = est.update_batch(t, acc_g, gyr_dps, mag_ut, relock_rows=relock_rows)
    dist = res.mag_status.disturbed if res.mag_status is not None else np.zeros(len(t))
    return enu_quat_from_frame_np("Android", res.quat_wxyz), np.asarray(dist, float)


def _recordings():
    folder = tyrex.unpack(tyrex.DEFAULT_DATA, Path("/tmp/tyrex_cache"))
    for n in tyrex.sequence_names(folder):
        s = tyrex.load_sequence(folder, n)
        yield "tyrex", n, s["t_s"], s["accel_g"], s["gyro_dps"], s["mag_ut"]
    for f in sorted(phone_cv.DEFAULT_BROAD.glob("*.mat")):
        tr = broad.load_trial(f)
        yield "broad", f.stem, np.arange(len(tr["acc"])) / tr["fs"], tr["acc"] / G, np.degrees(tr["gyr"]), tr["mag"]


def base() -> None:
    """Per recording: the live passes (each memory), kalman9 at every grid point not yet cached (npz)."""
    OUT.mkdir(parents=True, exist_ok=True)
    for kind, name, t, acc, gyr, mag in _recordings():
        path = OUT / f"{kind}_{name}.npz"
        out = dict(np.load(path)) if path.exists() else {}
        todo = [p for p in grid() if f"q_{key(p)}" not in out]
        if not todo:
            continue
        if "info" in out:
            info = json.loads(str(out["info"]))
        else:
            page = page_pass(t, acc, mag)
            info = {}
            for m in MEMORY_S:
                field, _, live = refined_field(t, acc, gyr, mag, m, page)
                v = live.calibration.hard_iron_ut if live.calibration is not None else (np.nan,) * 3
                info[f"{m:g}"] = {"first_in_use_s": live.first_in_use_s, "relocks": [int(r) for r in live.relock_rows],
                                  "v_end_ut": [float(x) for x in v], "handovers": live.handovers}
                out[f"mag_{m:g}"] = field
        for p in todo:
            field = mag if p["refine"] == "android" else out[f"mag_{p['memory_s']:g}"]
            rows = np.asarray(info[f"{p['memory_s']:g}"]["relocks"] if p["memory_s"] else [], int)
            rows = relocks(rows, p["relock"], t)
            if p["refine"].startswith("guard"):
                _, w, margin = p["refine"].split("-")
                field, use = guarded_field(t, mag, field, float(w), float(margin))
                rows = rows[use[rows]]  # no re-lock where the refinement is not in use
                out[f"use_{key(p)}"] = use
            q, d = run_kalman9(t, acc, gyr, field, p["gate"], rows)
            out[f"q_{key(p)}"], out[f"d_{key(p)}"] = q, d
        out |= {"t": t, "gyr": gyr, "info": json.dumps(info)}
        np.savez_compressed(path, **out)
        print(kind, name, json.dumps(info["60"]), flush=True)


HEAD_FIELD = {"refine": "live", "memory_s": 60.0, "relock": "pass", "gate": "shipped"}
"""The refinement under k9head's heading filter in the first run: the live pass as it ships (not tuned here)."""
HEAD_FIELDS = tuple({"refine": f"guard-{w:g}-{m:g}", "memory_s": 60.0, "relock": "early30", "gate": "shipped"}
                    for w, m in GUARDS)
"""The refined fields under k9head's heading filter in the second run (a grid dimension): each guard, the
early re-locks (kalman9's decisions and heading increments come from its run on the same field)."""


def head_points() -> list[dict]:
    """k9head's grid with the averaged start (better at every point of the sixth round) and the ungated points,
    on each `HEAD_FIELDS` field."""
    pts = [p for p in k9head_proto.grid() if p["init_mean"] == 1.0 or p["gate"] == "none"]
    return [p | {"field": key(f)} for f in HEAD_FIELDS for p in pts]


def sweep() -> dict:
    """Scores in phone_cv's layout: k9cal (the grid), k9headcal (k9head's grid on the refined field), VQF 9D."""
    seqs, trials, zs = k9head_proto.load_all()
    pts = grid()
    head_pts = head_points()
    algs = ("k9cal", "k9headcal", "kalman9", "vqf9d")
    scores = {"tyrex": {a: {} for a in algs}, "broad": {a: {} for a in algs},
              "grids": {"k9cal": pts, "k9headcal": head_pts}, "info": {}}
    for (kind, name), z in zs.items():
        c = dict(np.load(OUT / f"{kind}_{name}.npz"))
        scores["info"][name] = json.loads(str(c["info"]))
        score = lambda q: k9head_proto.score_q(kind, name, q, seqs, trials)  # noqa: E731
        scores[kind]["vqf9d"][name] = [score(z["v9"])]
        scores[kind]["kalman9"][name] = [score(z["q9"])]
        scores[kind]["k9cal"][name] = [score(c[f"q_{key(p)}"]) for p in pts]
        scores["info"][name]["disturbed_share"] = [float(np.nanmean(c[f"d_{key(p)}"])) for p in pts]
        zf = {}
        for f in HEAD_FIELDS:
            _, w, m = f["refine"].split("-")
            field, _ = guarded_field(c["t"], z["mag"], c["mag_60"], float(w), float(m))
            zf[key(f)] = z | {"mag": field, "q9": c[f"q_{key(f)}"], "d9": c[f"d_{key(f)}"]}
        scores[kind]["k9headcal"][name] = [score(k9head_proto.run_point(zf[p["field"]], p)) for p in head_pts]
        print(kind, name, file=sys.stderr, flush=True)
    return scores


def means(by_name: dict, i: int, subject: str = "") -> tuple[float, float, float]:
    """(clean, disturbed, BROAD) means of point i over {kind: {name: [scores]}} (subject: tyrex only)."""
    ty = {n: v for n, v in by_name["tyrex"].items() if n.startswith(subject)}
    clean = np.mean([v[i] for n, v in ty.items() if "NoDist" in n])
    dist = np.mean([v[i] for n, v in ty.items() if "_Dist_" in n])
    return float(clean), float(dist), float(np.mean([v[i] for v in by_name["broad"].values()]))


def hfmt(p: dict) -> str:
    return f"{k9head_proto.fmt(p)}, field={p.get('field', key(HEAD_FIELD))}"


def label(p: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in p.items())


def report(scores: dict) -> list[str]:
    """All-data means per point, then held out (phone_cv.cross_validate) for k9cal and k9headcal."""
    lines = ["all data: clean / disturbed / BROAD (°)"]
    per = lambda a, i=0: {k: scores[k][a] for k in ("tyrex", "broad")}  # noqa: E731
    lines.append("VQF 9D   %.2f / %.2f / %.2f" % means(per("vqf9d"), 0))
    lines.append("kalman9  %.2f / %.2f / %.2f" % means(per("kalman9"), 0))
    for i, p in enumerate(scores["grids"]["k9cal"]):
        share = np.mean([scores["info"][n]["disturbed_share"][i] for n in scores["tyrex"]["k9cal"] if "NoDist" in n])
        lines.append("%.2f / %.2f / %.2f  clean walks' disturbed share %.3f  %s"
                     % (means(per("k9cal"), i) + (share, label(p))))
    head = [(means(per("k9headcal"), i), hfmt(p)) for i, p in enumerate(scores["grids"]["k9headcal"])]
    lines.append("k9head on the refined field, the 10 best clean among those ≤ VQF 9D disturbed, then the 10 best"
                 " disturbed:")
    vq = means(per("vqf9d"), 0)
    ok = sorted((h for h in head if h[0][1] <= vq[1]), key=lambda h: h[0][0])[:10]
    for m, f in ok + sorted(head, key=lambda h: h[0][1])[:10]:
        lines.append("   %.2f / %.2f / %.2f  %s" % (m + (f,)))
    for alg in ("k9cal", "k9headcal"):
        phone_cv.VQF_OF[alg] = "vqf9d"  # phone_cv reads a filter's reference there (this process only)
        rep = phone_cv.cross_validate(scores, phone_cv.DEFAULT_BROAD, alg)
        held = {k: {n: [v[alg]] for n, v in rep["held_out"][k].items()} for k in ("tyrex", "broad")}
        lines.append(f"held out {alg}: clean / disturbed / BROAD %.2f / %.2f / %.2f" % means(held, 0))
        for s in ("Guillaume", "Jakob"):
            lines.append(f"   {s}: clean / disturbed %.2f / %.2f" % means(held, 0, s)[:2])
        for p in rep["picks"]:
            fmt = label if alg == "k9cal" else hfmt
            lines.append(f"   {p['fold']}: {fmt(p['pick'])}")
    objectives = _objectives_module()
    for alg in ("k9cal", "k9headcal"):
        # the same folds under the sixth round's other objectives (the mean and the worst of the three ratios)
        as_k6 = {k: {"k6head": scores[k][alg], "vqf9d": scores[k]["vqf9d"], "kalman9": scores[k]["kalman9"]}
                 for k in ("tyrex", "broad")} | {"grids": {"k6head": scores["grids"][alg]}}
        for name, agg in (("mean of the ratios", np.mean), ("worst of the ratios", np.max)):
            obj = lambda ty, br, agg=agg: agg(objectives.ratios(as_k6, ty, br), axis=0)  # noqa: E731
            rep = k9head_proto.cv(as_k6, obj)
            held = {k: {n: [v["k6head"]] for n, v in rep["held_out"][k].items()} for k in ("tyrex", "broad")}
            lines.append(f"held out {alg}, {name}: clean / disturbed / BROAD %.2f / %.2f / %.2f" % means(held, 0))
            for s in ("Guillaume", "Jakob"):
                lines.append(f"   {s}: clean / disturbed %.2f / %.2f" % means(held, 0, s)[:2])
            fmt = label if alg == "k9cal" else hfmt
            lines += [f"   {p['fold']}: {fmt(p['pick'])}" for p in rep["picks"]]
    for alg in ("vqf9d", "kalman9"):
        for s in ("", "Guillaume", "Jakob"):
            lines.append(f"{alg} {s or 'all'}: clean / disturbed / BROAD %.2f / %.2f / %.2f" % means(per(alg), 0, s))
    return lines


def _objectives_module():
    """docs/experiments/k9head/objectives.py (the sixth round's objective comparison), imported by path."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "docs" / "experiments" / "k9head" / "objectives.py"
    spec = importlib.util.spec_from_file_location("k9head_objectives", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main(argv: list[str]) -> int:
    cmd = argv[0] if argv else "cv"
    if cmd == "base":
        base()
        return 0
    path = OUT / "scores.json"
    if cmd == "sweep" or not path.exists():
        path.write_text(json.dumps(sweep()))
    print("\n".join(report(json.loads(path.read_text()))))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
