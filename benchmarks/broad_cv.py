"""Cross-validated tuning of the Kalman filters on BROAD: held-out accuracy next to VQF and imufusion, one run.

Why: KalmanParams' defaults were tuned on the shared BROAD trials, so their score there is a training
figure, not an estimate of the error on new data. This protocol tunes on some trials and scores on others.

Protocol (each step is one function below):
  * families (`family_of`): trials with the same trials.json group set are variants of one motion
    (01/03 slow rotation A/C, 10/12 slow translation A/C, 28/30 stationary magnet A/C, 32/34 attached
    magnet 1 cm/3 cm); a fold holds out one whole family (leave-one-family-out, `make_folds`), so a
    repetition of the held-out motion is never in the training set. The 15 shared trials give 11 folds.
  * scoring (`score_tasks`): every grid point is run on every trial once; a trial's score comes from
    that trial alone (each run starts a fresh filter), so the table can be computed up front.
  * tuning (`tune`): in each fold, the grid point with the lowest mean total RMSE over the training
    trials. `cross_validate` hands `tune` only the training rows; the held-out family is then scored
    with the pick. Each trial is held out exactly once, so the held-out figures cover all trials.
  * metric: broad.py's (BROAD's total/heading/inclination RMSE, one heading offset removed for 6-D).
  * grids (`GRIDS`): the parameters the KalmanParams docstring names as the main trade-offs, each
    at the shipped value and one or two others: accel_noise_g (tilt correction speed; kalman9's is
    accel_noise_9d_g), mag_noise_deg
    (heading correction speed, 9-D only), accel_lpf_s (global-frame low-pass: linear acceleration
    rejection against drift), mag_norm_tol (the |B| disturbance gate, 9-D only) and
    gyro_offset_rw_dps_rts (how fast the offset may drift; for kalman6 the only other lever on its
    unobserved heading drift). accel_inflation stays at V7's 3: BROAD barely tells it from 0.5 (0.005°),
    and only it keeps a long push from tilting the filter, which BROAD does not measure
    (tests/test_fusion_algorithms.py). σ_θ (gyro_noise_dps_rthz) is left out: the gains depend on σ_θ
    against the noise floors, which the grid already scales.

Caveat: the parameters off the grid keep their shipped values, which were tuned on all 15 trials, and
the grid is centred on the shipped values; so the held-out figure is still optimistic. An independent
check needs other trials (BROAD has 39).

Usage: python benchmarks/broad_cv.py --data ../shared/data/broad [--json] [--workers 2]
       [--grid9 "accel_noise_g=0.0075,0.015,0.03;mag_noise_deg=6,12,24"] [--grid6 ...] [--trials 01,03]
       python benchmarks/broad_cv.py --render report.json   (the markdown of a saved --json run)
       (or python benchmarks/broad.py --data ../shared/data/broad --cv)
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, fields, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.broad import REFERENCES, SIX_D, errors, load_trial, run_reference, run_studio  # noqa: E402
from studio.fusion import KalmanParams  # noqa: E402

GRIDS: dict[str, dict[str, tuple[float, ...]]] = {
    "kalman9": {"accel_noise_9d_g": (0.015, 0.03), "mag_noise_deg": (6.0, 12.0), "accel_lpf_s": (1.5, 2.0, 3.0),
                "mag_norm_tol": (0.05, 0.1), "gyro_offset_rw_dps_rts": (0.001, 0.002)},
    "kalman6": {"accel_noise_g": (0.0075, 0.015, 0.03), "accel_lpf_s": (1.5, 2.0, 3.0),
                "gyro_offset_rw_dps_rts": (0.001, 0.002)},
}
"""Grid axes per filter (values of KalmanParams fields); the shipped defaults are one of the points."""
CATEGORIES = ("slow rotation", "fast rotation", "slow translation", "fast translation", "with breaks",
              "combined", "tapping", "vibration", "stationary magnet", "attached magnet",
              "office environment", "mixed")
"""Report columns, in BROAD's order; a column appears when one of the trials falls in it."""
FRAME = "Android"  # board → ENU, what BROAD's ground truth is in (see broad.py)


class Fold(NamedTuple):
    """One leave-one-family-out fold: what was held out, what the training trials picked, and the scores."""

    held_out: tuple[str, ...]
    pick: int  # grid index chosen on the training trials
    train_mean_deg: float  # mean total RMSE of the pick over the training trials (what the tuner saw)
    held_out_deg: tuple[float, ...]  # total RMSE of the pick on each held-out trial


# ------------------------------------------------------------------ trials, families, folds
def load_meta(data_dir: Path) -> tuple[dict[str, list[str]], set[str]]:
    """(trial name → its trials.json groups, names of the level-0/1 groups: all_trials, (un)disturbed)."""
    meta = json.loads((Path(data_dir) / "trials.json").read_text(encoding="utf-8"))
    coarse = {g["name"] for g in meta["groups"] if g["level"] < 2}
    return {name: t["groups"] for name, t in meta["trials"].items()}, coarse


def family_of(groups: list[str], coarse: set[str]) -> str:
    """The motion family: the trial's fine groups. BROAD gives A/B/C repetitions (and 1 cm/3 cm) the same set."""
    return "+".join(g for g in groups if g not in coarse)


def category_of(groups: list[str]) -> str:
    """The report column of a trial: its disturbance, else 'with breaks', 'combined' or '<speed> <motion>'."""
    gs = set(groups)
    for dist in ("tapping", "vibration", "stationary_magnet", "attached_magnet", "office_environment", "mixed"):
        if dist in gs:
            return dist.replace("_", " ")
    if "with_breaks" in gs:
        return "with breaks"
    if "combined" in gs:
        return "combined"
    speed = "slow" if "slow" in gs else "fast"
    motion = "rotation" if "rotation" in gs else "translation"
    return f"{speed} {motion}"


def make_folds(families: dict[str, str]) -> list[tuple[str, ...]]:
    """Leave-one-family-out folds over `families` (trial → family): one fold per family, trials sorted."""
    by_family: dict[str, list[str]] = {}
    for name in sorted(families):
        by_family.setdefault(families[name], []).append(name)
    return [tuple(names) for names in by_family.values()]


# ------------------------------------------------------------------ grid and tuning
def expand_grid(axes: dict[str, tuple[float, ...]]) -> list[dict[str, float]]:
    """Every combination of the axes' values, as KalmanParams overrides (first axis slowest)."""
    keys = list(axes)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(axes[k] for k in keys))]


def with_defaults(grid: list[dict[str, float]]) -> tuple[list[dict[str, float]], int]:
    """(grid with the shipped defaults appended unless already a point, index of the defaults' point)."""
    base = KalmanParams()
    for i, point in enumerate(grid):
        if replace(base, **point) == base:
            return grid, i
    return grid + [{}], len(grid)


def tune(train_scores: dict[str, np.ndarray]) -> int:
    """Grid index with the lowest mean total RMSE over the given trials (trial → score per grid point).

    The tuner sees only what it is handed; `cross_validate` hands it the training trials of a fold.
    Ties go to the lower index."""
    table = np.array([train_scores[name] for name in sorted(train_scores)], dtype=float)
    return int(np.argmin(table.mean(axis=0)))


def cross_validate(scores: dict[str, np.ndarray], folds: list[tuple[str, ...]]) -> list[Fold]:
    """Per fold: tune on every trial outside it, score the pick on the trials inside it."""
    out = []
    for held in folds:
        train = {name: s for name, s in scores.items() if name not in held}
        pick = tune(train)
        train_mean = float(np.mean([s[pick] for s in train.values()]))
        out.append(Fold(held, pick, train_mean, tuple(float(scores[name][pick]) for name in held)))
    return out


# ------------------------------------------------------------------ running the filters
def _score_studio(path: str, alg: str, grid: list[dict[str, float]]):
    """(alg, trial, (n_points, 3) total/heading/incl RMSE deg, cpu s) of every grid point on one trial."""
    tr = load_trial(Path(path))
    t0 = time.process_time()  # cpu, not wall: the cores are shared, and the grid's cost is what matters
    rows = []
    for point in grid:
        q, _ = run_studio(alg, tr, FRAME, replace(KalmanParams(), **point))
        rows.append(errors(q, tr["quat"], tr["movement"], alg in SIX_D))
    return alg, tr["name"], np.array(rows), time.process_time() - t0


def _score_references(path: str, refs: tuple[str, ...]):
    """("references", trial, {reference: (total, heading, incl) RMSE deg}, cpu s) of the outside filters."""
    tr = load_trial(Path(path))
    t0 = time.process_time()
    out = {}
    for ref in refs:
        q, _ = run_reference(ref, tr)
        out[ref] = errors(q, tr["quat"], tr["movement"], ref in SIX_D)
    return "references", tr["name"], out, time.process_time() - t0


def score_tasks(files: list[Path], grids: dict[str, list[dict[str, float]]], refs: tuple[str, ...],
                workers: int, progress=None):
    """Run everything: (studio[alg][trial] → (n_points, 3) array, refs[ref][trial] → 3 values, cpu_s per kind).

    One task per (trial, filter) so a worker loads a trial once per filter; the long kalman9 tasks go
    first so the two workers finish together. workers ≤ 1 runs in this process (tests, profiling)."""
    tasks = [(_score_studio, (str(f), alg, grid)) for alg, grid in grids.items() for f in files]
    if refs:
        tasks += [(_score_references, (str(f), refs)) for f in files]
    studio: dict[str, dict[str, np.ndarray]] = {alg: {} for alg in grids}
    ref_out: dict[str, dict[str, tuple]] = {r: {} for r in refs}
    cpu_s: Counter = Counter()

    def take(result):
        kind, name, payload, sec = result
        if kind == "references":
            for r, e in payload.items():
                ref_out[r][name] = e
        else:
            studio[kind][name] = payload
        cpu_s[kind] += sec
        if progress:
            progress(f"{name} {kind} {sec:.1f} s cpu")

    if workers <= 1:
        for fn, a in tasks:
            take(fn(*a))
    else:
        with ProcessPoolExecutor(max_workers=min(workers, 2)) as pool:  # 2 shared cores: never more
            for fut in [pool.submit(fn, *a) for fn, a in tasks]:
                take(fut.result())
    return studio, ref_out, dict(cpu_s)


# ------------------------------------------------------------------ summaries
def by_category(per_trial: dict[str, tuple], cats: dict[str, str]) -> dict[str, float]:
    """Mean total RMSE per report column, plus 'mean' (of all trials, BROAD's) and mean heading/incl."""
    out = {}
    for c in CATEGORIES:
        vals = [e[0] for name, e in per_trial.items() if cats[name] == c]
        if vals:
            out[c] = float(np.mean(vals))
    arr = np.array(list(per_trial.values()), dtype=float)
    out["mean"], out["mean heading"], out["mean incl."] = (float(v) for v in arr.mean(axis=0))
    return out


def studio_rows(alg: str, table: dict[str, np.ndarray], folds: list[Fold], default_i: int, cats: dict[str, str]):
    """The three rows of one studio filter: CV held-out, grid best on all trials, shipped defaults."""
    held = {}
    for f in folds:
        for name in f.held_out:
            held[name] = tuple(table[name][f.pick])
    best_all = tune({n: s[:, 0] for n, s in table.items()})
    return {
        f"**{alg}, CV held-out**": by_category(held, cats),
        f"{alg}, grid best on all trials (training figure)":
            by_category({n: tuple(s[best_all]) for n, s in table.items()}, cats),
        f"{alg}, shipped defaults (tuned on these trials)":
            by_category({n: tuple(s[default_i]) for n, s in table.items()}, cats),
    }, best_all


REF_LABELS = {"vqf9d": "VQF 9D", "vqf6d": "VQF 6D", "imufusion9d": "imufusion 9D", "imufusion6d": "imufusion 6D"}


def fmt_params(point: dict[str, float]) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in point.items()) or "shipped defaults"


def markdown(report: dict) -> str:
    """The report as markdown: the accuracy table, then each filter's picks per fold."""
    rows = report["rows"]
    cols = [c for c in CATEGORIES if any(c in r for r in rows.values())] + ["mean", "mean heading", "mean incl."]
    lines = [f"BROAD, {report['n_trials']} trials, {report['n_folds']} leave-one-family-out folds; "
             "total RMSE (deg) per category, mean of per-trial RMSE, one heading offset removed for the 6-D "
             "filters (kalman6, VQF 6D, imufusion 6D); all rows from one run",
             "", "| filter | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for label, r in rows.items():
        lines.append(f"| {label} | " + " | ".join(f"{r[c]:.2f}" if c in r else "" for c in cols) + " |")
    for alg, cv in report["cv"].items():
        lines += ["", f"**{alg}** picks per fold (grid of {len(cv['grid'])}; tuned on the training trials only):", "",
                  "| held out | pick | training mean | held-out mean |", "|---|---|---|---|"]
        for f in cv["folds"]:
            lines.append(f"| {', '.join(n[:2] for n in f['held_out'])} | {fmt_params(cv['grid'][f['pick']])} | "
                         f"{f['train_mean_deg']:.2f} | {np.mean(f['held_out_deg']):.2f} |")
        top, k = cv["most_picked"]
        lines += ["", f"most often picked: {fmt_params(cv['grid'][top])} ({k} of {len(cv['folds'])} folds); "
                      f"best on all trials: {fmt_params(cv['grid'][cv['best_all']])}; "
                      f"shipped defaults: {fmt_params(cv['grid'][cv['default']])}"]
    t = report["timing_s"]
    lines += ["", f"run time {t['wall']:.0f} s wall on {report['workers']} worker(s); "
                  + ", ".join(f"{k} {v:.0f} s cpu" for k, v in t["cpu"].items())
                  + "; one trial, one parameter set: "
                  + ", ".join(f"{k} {v:.2f} s cpu" for k, v in t["per_trial_run"].items())]
    return "\n".join(lines)


def parse_grid(text: str) -> dict[str, tuple[float, ...]]:
    """'name=v1,v2;name2=v3' → axes; names must be KalmanParams fields."""
    names = {f.name for f in fields(KalmanParams)}
    axes = {}
    for part in filter(None, (p.strip() for p in text.split(";"))):
        k, v = part.split("=", 1)
        if k.strip() not in names:
            raise SystemExit(f"unknown KalmanParams field {k.strip()!r}")
        axes[k.strip()] = tuple(float(x) for x in v.split(","))
    return axes


def build_report(data_dir: Path, grids_axes: dict[str, dict], refs: tuple[str, ...], workers: int,
                 trials: str = "", progress=None) -> dict:
    """Score, cross-validate and summarise; the dict `--json` prints."""
    t0 = time.perf_counter()
    groups, coarse = load_meta(data_dir)
    files = sorted(f for f in Path(data_dir).glob("*.mat") if f.stem in groups)
    if trials:
        files = [f for f in files if f.name.startswith(tuple(trials.split(",")))]
    names = [f.stem for f in files]
    cats = {n: category_of(groups[n]) for n in names}
    folds = make_folds({n: family_of(groups[n], coarse) for n in names})
    grids, defaults = {}, {}
    for alg, axes in grids_axes.items():
        grids[alg], defaults[alg] = with_defaults(expand_grid(axes))
    studio, ref_out, cpu = score_tasks(files, grids, refs, workers, progress)
    rows, cv = {}, {}
    for alg, table in studio.items():
        fs = cross_validate({n: s[:, 0] for n, s in table.items()}, folds)
        r, best_all = studio_rows(alg, table, fs, defaults[alg], cats)
        rows.update(r)
        picks = Counter(f.pick for f in fs).most_common(1)[0]
        cv[alg] = {"grid": grids[alg], "default": defaults[alg], "best_all": best_all, "most_picked": list(picks),
                   "folds": [f._asdict() for f in fs],
                   "per_trial": {n: s.tolist() for n, s in table.items()}}
    for ref, per in ref_out.items():
        rows[REF_LABELS.get(ref, ref)] = by_category(per, cats)
    runs = {alg: len(files) * len(g) for alg, g in grids.items()}
    return {"n_trials": len(names), "n_folds": len(folds), "folds": [list(f) for f in folds], "categories": cats,
            "workers": workers, "rows": rows, "cv": cv,
            "references_per_trial": {r: {n: list(e) for n, e in per.items()} for r, per in ref_out.items()},
            "shipped_defaults": asdict(KalmanParams()),
            "timing_s": {"wall": time.perf_counter() - t0, "cpu": cpu,
                         "per_trial_run": {a: cpu[a] / runs[a] for a in runs if runs[a]}}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="../shared/data/broad")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes, at most 2")
    ap.add_argument("--grid9", help="kalman9 grid, 'field=v1,v2;field2=...' (default: GRIDS)")
    ap.add_argument("--grid6", help="kalman6 grid, same form; 'none' skips kalman6")
    ap.add_argument("--no-reference", action="store_true", help="skip VQF and imufusion")
    ap.add_argument("--trials", default="", help="comma-separated trial number prefixes (default: all)")
    ap.add_argument("--quiet", action="store_true", help="no progress on stderr")
    ap.add_argument("--render", metavar="JSON", help="print the markdown of a saved --json report, run nothing")
    args = ap.parse_args(argv)
    if args.render:
        print(markdown(json.loads(Path(args.render).read_text(encoding="utf-8"))))
        return 0
    grids = {}
    for alg, text in (("kalman9", args.grid9), ("kalman6", args.grid6)):
        if text != "none":
            grids[alg] = parse_grid(text) if text else GRIDS[alg]
    progress = None if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    report = build_report(Path(args.data), grids, () if args.no_reference else REFERENCES,
                          max(1, min(args.workers, 2)), args.trials, progress)
    if args.json:
        print(json.dumps(report, default=float))
    else:
        print(markdown(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
