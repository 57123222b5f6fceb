"""The BROAD cross-validation protocol: folds keep a motion's variants together, tuning never sees held-out data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from benchmarks import broad, broad_cv
from studio.fusion import KalmanParams

SHARED_BROAD = Path(__file__).resolve().parents[2] / "shared" / "data" / "broad"
COARSE = ["all_trials", "undisturbed", "disturbed"]
TRIALS = {  # BROAD's own group sets (trials.json), cut down to seven trials
    "01_undisturbed_slow_rotation_A": ["all_trials", "undisturbed", "rotation", "slow", "no_breaks"],
    "03_undisturbed_slow_rotation_C": ["all_trials", "undisturbed", "rotation", "slow", "no_breaks"],
    "04_undisturbed_slow_rotation_with_breaks_A": ["all_trials", "undisturbed", "rotation", "slow", "with_breaks"],
    "24_disturbed_tapping_A": ["all_trials", "disturbed", "tapping"],
    "28_disturbed_stationary_magnet_A": ["all_trials", "disturbed", "stationary_magnet"],
    "30_disturbed_stationary_magnet_C": ["all_trials", "disturbed", "stationary_magnet"],
    "32_disturbed_attached_magnet_1cm": ["all_trials", "disturbed", "attached_magnet"],
    "34_disturbed_attached_magnet_3cm": ["all_trials", "disturbed", "attached_magnet"],
}


def write_meta(folder: Path, trials: dict[str, list[str]]) -> None:
    groups = [{"name": g, "level": 0 if g == "all_trials" else 1, "category": ""} for g in COARSE]
    fine = sorted({g for gs in trials.values() for g in gs} - set(COARSE))
    groups += [{"name": g, "level": 2, "category": "x"} for g in fine]
    meta = {"groups": groups, "trials": {n: {"description": n, "groups": gs} for n, gs in trials.items()}}
    (folder / "trials.json").write_text(json.dumps(meta), encoding="utf-8")


def folds_of(trials: dict[str, list[str]], tmp_path: Path) -> list[tuple[str, ...]]:
    write_meta(tmp_path, trials)
    groups, coarse = broad_cv.load_meta(tmp_path)
    return broad_cv.make_folds({n: broad_cv.family_of(g, coarse) for n, g in groups.items()})


def test_folds_hold_out_whole_motion_families(tmp_path):
    folds = folds_of(TRIALS, tmp_path)
    assert [[n[:2] for n in f] for f in folds] == [["01", "03"], ["04"], ["24"], ["28", "30"], ["32", "34"]]
    flat = [n for f in folds for n in f]
    assert sorted(flat) == sorted(TRIALS) and len(flat) == len(set(flat))  # every trial held out exactly once


@pytest.mark.skipif(not (SHARED_BROAD / "trials.json").exists(), reason="shared BROAD data not present")
def test_the_shared_trials_give_eleven_folds():
    groups, coarse = broad_cv.load_meta(SHARED_BROAD)
    names = sorted(f.stem for f in SHARED_BROAD.glob("*.mat"))
    folds = broad_cv.make_folds({n: broad_cv.family_of(groups[n], coarse) for n in names})
    pairs = [tuple(n[:2] for n in f) for f in folds if len(f) > 1]
    assert len(names) == 15 and len(folds) == 11
    assert pairs == [("01", "03"), ("10", "12"), ("28", "30"), ("32", "34")]


def test_categories_follow_the_groups():
    cat = {n[:2]: broad_cv.category_of(g) for n, g in TRIALS.items()}
    assert cat == {"01": "slow rotation", "03": "slow rotation", "04": "with breaks", "24": "tapping",
                   "28": "stationary magnet", "30": "stationary magnet", "32": "attached magnet",
                   "34": "attached magnet"}
    assert broad_cv.category_of(["undisturbed", "translation", "fast", "no_breaks"]) == "fast translation"
    assert broad_cv.category_of(["undisturbed", "combined", "fast", "no_breaks"]) == "combined"


def test_the_grid_holds_the_shipped_defaults_once():
    d = KalmanParams()
    grid = broad_cv.expand_grid({"accel_noise_g": (d.accel_noise_g / 2, d.accel_noise_g),
                                 "mag_noise_deg": (d.mag_noise_deg / 2, d.mag_noise_deg)})
    assert grid[1] == {"accel_noise_g": d.accel_noise_g / 2, "mag_noise_deg": d.mag_noise_deg}  # first axis slowest
    assert broad_cv.with_defaults(grid) == (grid, 3)
    off = broad_cv.expand_grid({"accel_noise_g": (4 * d.accel_noise_g,)})
    assert broad_cv.with_defaults(off) == (off + [{}], 1)  # appended, as the empty override


# Constructed case: grid x = 0, 1, 2; trial score (x − target)². Families A (two trials, target 0),
# B and C (target 2). Held out A, the training trials (B, C) want x = 2; held out B, the training trials
# (a1, a2, c) average 4/3, 1, 8/3, so x = 1; likewise for C. On all four trials x = 1 is best (mean 1).
X = np.array([0.0, 1.0, 2.0])
TARGETS = {"a1": 0.0, "a2": 0.0, "b": 2.0, "c": 2.0}
FOLDS = [("a1", "a2"), ("b",), ("c",)]


def constructed_scores() -> dict[str, np.ndarray]:
    return {n: (X - t) ** 2 for n, t in TARGETS.items()}


def test_the_grid_search_picks_the_known_best():
    folds = broad_cv.cross_validate(constructed_scores(), FOLDS)
    assert [f.pick for f in folds] == [2, 1, 1]
    assert [f.held_out_deg for f in folds] == [(4.0, 4.0), (1.0,), (1.0,)]
    assert [f.train_mean_deg for f in folds] == [0.0, 1.0, 1.0]
    assert broad_cv.tune(constructed_scores()) == 1  # the training figure on all trials: mean 1.0
    held = [v for f in folds for v in f.held_out_deg]
    assert np.mean(held) == 2.5  # the held-out mean is worse than the 1.0 the training figure promises


def test_the_tuner_never_sees_a_held_out_trial(monkeypatch):
    seen = []
    real_tune = broad_cv.tune
    monkeypatch.setattr(broad_cv, "tune", lambda train: seen.append(set(train)) or real_tune(train))
    broad_cv.cross_validate(constructed_scores(), FOLDS)
    assert seen == [{"b", "c"}, {"a1", "a2", "c"}, {"a1", "a2", "b"}]


def test_poisoning_the_held_out_trials_changes_no_pick():
    clean = broad_cv.cross_validate(constructed_scores(), FOLDS)
    for i, held in enumerate(FOLDS):
        scores = constructed_scores()
        for n in held:
            scores[n] = np.array([0.0, 50.0, 50.0])  # would pull any tuner that saw it to x = 0
        fold = broad_cv.cross_validate(scores, FOLDS)[i]
        assert fold.pick == clean[i].pick
        assert fold.held_out_deg == (50.0,) * len(held)  # scored with the pick, on the poisoned data


# ------------------------------------------------------------------ end to end on synthetic trials
def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def _rotmat(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def write_synthetic_trial(path: Path, seed: int, seconds: float = 12.0, fs_hz: float = 100.0) -> None:
    """A BROAD-format trial: smooth rotation, ENU ground truth, gyro offset ≈ 1 °/s (tilt drifts without accel)."""
    rng = np.random.default_rng(seed)
    n, dt = int(seconds * fs_hz), 1.0 / fs_hz
    t = np.arange(n) * dt
    ph = rng.uniform(0, 6, 3)
    w = np.radians(40) * np.column_stack((np.sin(0.7 * t + ph[0]), np.cos(0.5 * t + ph[1]), 0.7 * np.sin(0.3 * t + ph[2])))
    q = np.empty((n, 4))
    q[0] = (1, 0, 0, 0)
    for k in range(n - 1):  # body rate: q ← q ⊗ exp(ω·dt)
        a = w[k] * dt
        ang = np.linalg.norm(a)
        q[k + 1] = _qmul(q[k], np.r_[np.cos(ang / 2), np.sin(ang / 2) * a / ang])
    r_t = np.array([_rotmat(qk).T for qk in q])  # ENU → board
    acc = r_t @ np.array([0.0, 0.0, 9.80665]) + rng.normal(0, 0.02, (n, 3))
    mag = r_t @ np.array([0.0, 20.0, -40.0])
    gyr = w + np.array([0.02, -0.015, 0.01]) + rng.normal(0, 0.002, (n, 3))
    scipy.io.savemat(path, {"imu_acc": acc, "imu_gyr": gyr, "imu_mag": mag, "opt_quat": q,
                            "sampling_rate": fs_hz, "movement": np.ones((n, 1), bool)})


def test_the_command_runs_the_protocol_end_to_end(tmp_path, capsys, monkeypatch):
    trials = {n: TRIALS[n] for n in ("01_undisturbed_slow_rotation_A", "03_undisturbed_slow_rotation_C",
                                     "24_disturbed_tapping_A")}
    write_meta(tmp_path, trials)
    for seed, name in enumerate(trials):
        write_synthetic_trial(tmp_path / f"{name}.mat", seed)
    seen = []
    real_tune = broad_cv.tune
    monkeypatch.setattr(broad_cv, "tune", lambda train: seen.append(sorted(train)) or real_tune(train))
    # 1000 g: the accelerometer is all but ignored (kalman9 reads its own floor, accel_noise_9d_g)
    grid = f"accel_noise_g={KalmanParams().accel_noise_g:g},1000"
    grid9 = f"accel_noise_9d_g={KalmanParams().accel_noise_9d_g:g},1000"
    assert broad.main(["--data", str(tmp_path), "--cv", "--json", "--no-reference", "--workers", "1",
                       "--quiet", "--grid9", grid9, "--grid6", grid]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["n_trials"] == 3 and rep["folds"] == [list(trials)[:2], list(trials)[2:]]
    # per fold, then once on all trials for the training figure, per filter
    assert seen == [["24_disturbed_tapping_A"], list(trials)[:2], list(trials)] * 2
    for alg in ("kalman9", "kalman6"):
        cv = rep["cv"][alg]
        per = {n: np.array(v) for n, v in cv["per_trial"].items()}
        # the known best: the shipped noise floor (under 4°: 12 s trials are mostly the start-up convergence)
        assert all(per[n][0, 0] < min(4.0, per[n][1, 0]) for n in per)
        assert cv["default"] == 0 and cv["best_all"] == 0 and [f["pick"] for f in cv["folds"]] == [0, 0]
        held = rep["rows"][f"**{alg}, CV held-out**"]
        assert held["mean"] == pytest.approx(np.mean([per[n][0, 0] for n in per]))
        assert held["slow rotation"] == pytest.approx(np.mean([per[n][0, 0] for n in list(trials)[:2]]))
        assert held["tapping"] == pytest.approx(per["24_disturbed_tapping_A"][0, 0])
