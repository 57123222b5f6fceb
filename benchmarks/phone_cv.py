"""One tuning for every board, held out twice: tyrex leave-one-subject-out and BROAD leave-one-family-out, beside VQF.

Why: the Kalman filters' parameters are one set for every board (KalmanParams), so the figure that
says what a new board will see is a held-out one, from data the choice never saw. Two data sets, two
worlds: BROAD (a rig turned and shaken by hand, benchmarks/broad_cv.py) and tyrex (a Nexus 5 carried
walking by two people, benchmarks/tyrex.py).

Protocol:
  * every grid point (`GRIDS`, KalmanParams fields) runs once on every tyrex sequence and every BROAD
    trial; a run starts a fresh filter, so each score comes from its own recording alone;
  * the objective of a choice on a training set is its mean error relative to VQF's on the same
    recordings, averaged over the two data sets: mean(studio)/mean(VQF) on the tyrex training
    sequences (benchmarks/tyrex.py's error) plus the same on the BROAD training trials (total RMSE),
    halved. Relative, so that neither data set's degrees outweigh the other's;
  * tyrex folds: hold out one subject; train on the other subject and all of BROAD;
  * BROAD folds: hold out one family (broad_cv's families); train on the others and all of tyrex;
  * every recording is held out exactly once; the held-out figures are the picks' scores there.
    The pick is one parameter set per fold, used on both data sets alike (never per recording).

Usage: python benchmarks/phone_cv.py [--tyrex ../shared/data/tyrex] [--broad ../shared/data/broad]
       [--cache /tmp/tyrex_cache] [--workers 2] [--algorithms kalman6,kalman9] [--json out.json]
       python benchmarks/phone_cv.py --render out.json   (the markdown of a saved run)
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import broad, broad_cv, tyrex  # noqa: E402
from studio.fusion import KalmanParams  # noqa: E402

LAG_S = (1.5, 2.0, 3.0)
"""The tilt lag model's time constants tried (kalman6_lag_lpf_s, kalman9_lag_lpf_s; 0 = off, the former filter)."""
K9_FORMER = {"accel_motion_inflation_9d": 0.0, "mag_noise_deg": 24.0, "mag_ref_tau_s": 20.0}
"""kalman9's tilt variance for motion, heading noise and field-reference time constant before this grid tried them
(each point spells them, so that its scores do not depend on the shipped defaults)."""
K6_SLOW_TILT = ((0.015, 0.005), (0.015, 0.0075), (0.03, 0.01), (0.03, 0.015), (0.06, 0.03))
"""kalman6's (accel_noise_g, offset_motion_min_share) pairs with a slower tilt and a larger floor in proportion:
the offset learns from the tilt rows in proportion to their gain, so tests/test_phone_offset.py's carried bounce
still teaches a true-zero offset less than 0.1 °/s (0.086, 0.091, 0.072 °/s at 0.015/0.0075, 0.03/0.015,
0.06/0.03). 12 of 13 folds pick 0.015/0.0075, the shipped defaults since (docs/fusion.md)."""
K6_TILT_LPF = ({"accel_lpf_s": 2.0}, {"accel_lpf_s": 3.0}, {"accel_lpf_s": 3.0, "offset_motion_g": 0.01},
               {"accel_lpf_s": 3.0, "offset_motion_min_share": 0.0125})
"""kalman6 with a longer tilt low-pass (accel_lpf_s, VQF's is 3 s; shipped 1.5 s), else the shipped defaults: the
swinging and pocket walks' tilt error is linear acceleration let through (issue #26 goal 3, branch k6tilt; on the
24 walks tilt 2.19° → 2.08° clean at 3 s, disturbed 2.08° → 2.09°, error 5.42° → 5.71° disturbed). No fold picks
one (2026-12-25), so held out is the shipped 1.5 s's (docs/fusion.md, "Why kalman6's tilt trails VQF 6D's")."""
STAGE = {"kalman6": ({"tilt_stage_6d_s": 0.0}, {"tilt_stage_6d_s": 1.5}, {"tilt_stage_6d_s": 3.0},
                     {"tilt_stage_lpf_s": 3.0}),
         "kalman9": ({"tilt_stage_9d_s": 0.0}, {"tilt_stage_9d_s": 2.0}, {"tilt_stage_9d_s": 3.0},
                     {"tilt_stage_lpf_s": 3.0})}
"""The output tilt stage beside its defaults (kalman6 τ 2 s, kalman9 1.5 s, low-pass 1.5 s; studio/fusion/tilt_stage.py):
off (0, the filter's own pose), other time constants, the longer low-pass; every other point runs the default stage."""
GRIDS: dict[str, list[dict[str, float]]] = {
    "kalman6": broad_cv.expand_grid({"accel_noise_g": (0.0075, 0.06), "offset_motion_g": (0.0,),
                                     "offset_motion_min_share": (0.0,)})
    + broad_cv.expand_grid({"accel_noise_g": (0.0075, 0.06), "offset_motion_g": (0.005, 0.01),
                            "offset_motion_min_share": (0.0, 0.003, 0.005)})
    + [{"accel_noise_g": a, "offset_motion_g": 0.005, "offset_motion_min_share": f} for a, f in K6_SLOW_TILT]
    + [dict(p) for p in K6_TILT_LPF] + [dict(p) for p in STAGE["kalman6"]],
    "kalman9": [{"accel_noise_9d_g": 0.0075, "mag_innovation_sigmas": 0.0, "kalman9_lag_lpf_s": 0.0} | K9_FORMER]
    + [p | K9_FORMER for p in broad_cv.expand_grid({"accel_noise_9d_g": (0.0075, 0.03),
                                                    "kalman9_lag_lpf_s": (0.0, 2.0, 3.0),
                                                    "mag_innovation_sigmas": (3.0,)})]
    + broad_cv.expand_grid({"accel_noise_9d_g": (0.0075,), "kalman9_lag_lpf_s": (2.0,), "mag_innovation_sigmas": (3.0,),
                            "accel_motion_inflation_9d": (0.3, 1.0, 3.0), "mag_noise_deg": (24.0, 28.0),
                            "mag_ref_tau_s": (9.0, 20.0)})
    + [dict(p) for p in STAGE["kalman9"]],
}
"""Grid points per filter (KalmanParams overrides; {} values are the shipped defaults): only points the
studio can ship. accel_noise_g is the tilt rows' noise floor (how fast the tilt follows the accelerometer);
offset_motion_g (kalman6) the linear-acceleration level at which the tilt rows' correction of the gyro
offset is halved, offset_motion_min_share the least share it leaves (without offset_motion_g there is no
share, so the floor is tried with it only; 0.01, better on the walks, cannot ship: tests/test_phone_offset.py's
bounce then teaches a true-zero offset 0.17 °/s, beyond the 0.1 it allows); kalman9's accel_motion_inflation_9d
its tilt variance for motion (0 before), mag_ref_tau_s its field reference's time constant; mag_noise_deg is
the heading's correction speed, mag_norm_tol and mag_dip_tol_deg the
field gate (|B| and dip): strict (5 %, 8°, the former defaults) or VQF's (10 %, 10°); the slow heading
is tried with VQF's gate only. init_offset_dps (the offset's prior σ) stays at the shipped 0.5 °/s: the
protocol picked 0.05 in every fold, but a board with an uncompensated 1 °/s offset that never rests
then learns it too slowly (tests/test_broad_cv.py's end-to-end trial needs ≥ 0.2 °/s), so a held-out figure at 0.05 describes a filter the studio does not ship. The machine is shared: each
point costs ≈ 40 s of CPU over both data sets."""
VQF_OF = {"kalman9": "vqf9d", "kalman6": "vqf6d"}
DEFAULT_BROAD = Path(__file__).resolve().parents[2] / "shared" / "data" / "broad"


def code_key() -> str:
    """A digest of the fusion code and these benchmarks: cached scores are reused only by the same code."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parents[1]
    for f in sorted((root / "studio" / "fusion").glob("*.py")) + [root / "benchmarks" / "tyrex.py",
                                                                   root / "benchmarks" / "broad.py"]:
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _cached(task, args, cache: Path, key: str):
    """task(args), its result kept under cache/scores (keyed by the code, the task and its grid)."""
    name = hashlib.sha256(repr((key, task.__name__, args)).encode()).hexdigest()[:24]
    path = cache / "scores" / f"{name}.json"
    if path.exists():
        return tuple(json.loads(path.read_text(encoding="utf-8")))
    out = task(args)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out), encoding="utf-8")
    return out


def _tyrex_task(args):
    folder, name, alg, grid, cache = args
    seq = tyrex.load_sequence(Path(folder), name)
    if alg in tyrex.VQF:
        return "tyrex", alg, name, [tyrex.evaluate(alg, seq, cache=Path(cache))["error"]]
    return "tyrex", alg, name, [tyrex.evaluate(alg, seq, replace(KalmanParams(), **p))["error"] for p in grid]


def _broad_task(args):
    path, alg, grid = args
    tr = broad.load_trial(Path(path))
    if alg in tyrex.VQF:
        return "broad", alg, tr["name"], [broad.errors(broad.run_reference(alg, tr)[0], tr["quat"], tr["movement"],
                                                       alg in broad.SIX_D)[0]]
    out = []
    for p in grid:
        q, _ = broad.run_studio(alg, tr, broad_cv.FRAME, replace(KalmanParams(), **p))
        out.append(broad.errors(q, tr["quat"], tr["movement"], alg in broad.SIX_D)[0])
    return "broad", alg, tr["name"], out


def run_all(tyrex_dir: Path, broad_dir: Path, cache: Path, algs: list[str], workers: int) -> dict:
    """Scores of every grid point and of VQF on every recording: {set: {alg: {name: [deg per point]}}}."""
    folder = tyrex.unpack(tyrex_dir, cache)
    names = tyrex.sequence_names(folder)
    for n in names:  # VQF's outputs once, in this process, before the workers read the cache
        tyrex.run_vqf(tyrex.load_sequence(folder, n), cache)
    grids = {a: GRIDS[a] for a in algs}
    files = sorted(broad_dir.glob("*.mat"))
    refs = [VQF_OF[a] for a in algs]
    tasks = [(_broad_task, (str(f), a, grids.get(a))) for a in algs + refs for f in files]
    tasks += [(_tyrex_task, (str(folder), n, a, grids.get(a), str(cache))) for a in algs + refs for n in names]
    key = code_key()
    out: dict = {"tyrex": {a: {} for a in algs + refs}, "broad": {a: {} for a in algs + refs}, "grids": grids}
    with ProcessPoolExecutor(max(1, workers)) as ex:
        for fut in as_completed([ex.submit(_cached, fn, a, cache, key) for fn, a in tasks]):
            kind, alg, name, scores = fut.result()
            out[kind][alg][name] = scores
            print(f"{kind} {alg} {name}", file=sys.stderr, flush=True)
    return out


def objective(scores: dict, alg: str, tyrex_names: list[str], broad_names: list[str]) -> np.ndarray:
    """Per grid point: (mean error / VQF's mean) on the given tyrex sequences and BROAD trials, averaged."""
    ref = VQF_OF[alg]
    parts = []
    for kind, names in (("tyrex", tyrex_names), ("broad", broad_names)):
        if names:
            mine = np.mean([scores[kind][alg][n] for n in names], axis=0)
            parts.append(mine / np.mean([scores[kind][ref][n][0] for n in names]))
    return np.mean(parts, axis=0)


def folds(scores: dict, broad_dir: Path) -> list[tuple[str, list[str], list[str]]]:
    """(fold name, held-out tyrex sequences, held-out BROAD trials): one per subject, one per family."""
    seqs = sorted(next(iter(scores["tyrex"].values())))
    trials = sorted(next(iter(scores["broad"].values())))
    out = [(f"tyrex {s}", [n for n in seqs if tyrex.describe(n)["subject"] == s], [])
           for s in sorted({tyrex.describe(n)["subject"] for n in seqs})]
    groups, coarse = broad_cv.load_meta(broad_dir)
    for held in broad_cv.make_folds({n: broad_cv.family_of(groups[n], coarse) for n in trials}):
        out.append((f"BROAD {'+'.join(held)}", [], list(held)))
    return out


def cross_validate(scores: dict, broad_dir: Path, alg: str) -> dict:
    """Held-out error of every recording under its fold's pick, the picks, and VQF beside them."""
    seqs = sorted(scores["tyrex"][alg])
    trials = sorted(scores["broad"][alg])
    held: dict = {"tyrex": {}, "broad": {}}
    picks = []
    for fold, ty, br in folds(scores, broad_dir):
        pick = int(np.argmin(objective(scores, alg, [n for n in seqs if n not in ty], [n for n in trials if n not in br])))
        picks.append({"fold": fold, "pick": scores["grids"][alg][pick]})
        for kind, names in (("tyrex", ty), ("broad", br)):
            for n in names:
                held[kind][n] = {alg: scores[kind][alg][n][pick], VQF_OF[alg]: scores[kind][VQF_OF[alg]][n][0]}
    return {"held_out": held, "picks": picks}


def _default_score(scores: dict, kind: str, alg: str, name: str) -> float:
    grid = scores["grids"][alg]
    i = next(i for i, p in enumerate(grid) if replace(KalmanParams(), **p) == KalmanParams())
    return scores[kind][alg][name][i]


def render(report: dict) -> str:
    """Markdown: held-out error per recording and per category, each filter beside VQF and its shipped
    defaults (the defaults are a grid point, so their column is not held out), then the picks."""
    algs = list(report["cv"])
    held = {a: report["cv"][a]["held_out"] for a in algs}
    cols = [(a, k) for a in algs for k in (a, "defaults", VQF_OF[a])]
    label = {a: f"{a} held out" for a in algs} | {VQF_OF[a]: VQF_OF[a] for a in algs}
    head = "| recording | " + " | ".join(label[k] if k != "defaults" else f"{a} shipped" for a, k in cols) + " |"
    lines = [head, "|---|" + "---:|" * len(cols)]
    groups, _ = broad_cv.load_meta(Path(report["broad_dir"]))

    def cell(a: str, kind: str, n: str, k: str) -> float:
        # the shipped defaults are looked up now, so a saved run renders against today's KalmanParams
        return _default_score(report["scores"], kind, a, n) if k == "defaults" else held[a][kind][n][k]

    cats: dict[str, list[tuple[str, str]]] = {}
    for kind in ("tyrex", "broad"):
        for n in sorted(held[algs[0]][kind]):
            lines.append(f"| {n} | " + " | ".join(f"{cell(a, kind, n, k):.2f}" for a, k in cols) + " |")
            if kind == "tyrex":
                d = tyrex.describe(n)
                keys = (f"tyrex {d['area']}", f"tyrex {d['area']}, {d['subject']}", f"tyrex {d['mode']}")
            else:
                keys = (f"BROAD {broad_cv.category_of(groups[n])}", "BROAD all 15 trials")
            for c in keys:
                cats.setdefault(c, []).append((kind, n))
    for c in sorted(cats, key=lambda c: (c.split()[0] == "BROAD", "," in c, c)):
        rs = cats[c]
        lines.append(f"| **{c}** ({len(rs)}) | " + " | ".join(
            f"**{np.mean([cell(a, kind, n, k) for kind, n in rs]):.2f}**" for a, k in cols) + " |")
    for a in algs:
        lines.append(f"\nPicks of {a} per fold: " + "; ".join(
            f"{p['fold']}: {', '.join(f'{k}={v:g}' for k, v in p['pick'].items()) or 'defaults'}"
            for p in report["cv"][a]["picks"]))
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tyrex", default=str(tyrex.DEFAULT_DATA))
    ap.add_argument("--broad", default=str(DEFAULT_BROAD))
    ap.add_argument("--cache", default="/tmp/tyrex_cache")
    ap.add_argument("--algorithms", default="kalman6,kalman9")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default="", help="also save the report (scores, folds, picks) here")
    ap.add_argument("--render", default="", help="print the markdown of a saved report and stop")
    args = ap.parse_args(argv)
    if args.render:
        print(render(json.loads(Path(args.render).read_text(encoding="utf-8"))))
        return 0
    algs = [a for a in args.algorithms.split(",") if a]
    scores = run_all(Path(args.tyrex), Path(args.broad), Path(args.cache), algs, args.workers)
    report = {"broad_dir": args.broad, "scores": scores,
              "cv": {a: cross_validate(scores, Path(args.broad), a) for a in algs}}
    if args.json:
        Path(args.json).write_text(json.dumps(report), encoding="utf-8")
    print(render(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
