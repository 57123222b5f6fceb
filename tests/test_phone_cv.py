"""The phone protocol: tyrex scored as its README says, folds by subject and by BROAD family, picks never see the held-out data."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from benchmarks import phone_cv, tyrex
from tests.test_broad_cv import TRIALS, write_meta


def _sequence(n=600, seed=3) -> dict:
    """A fake tyrex sequence: random attitudes at 60 Hz frames (phone times = frames' times)."""
    rot = Rotation.random(n, random_state=seed)
    xyzw = rot.as_quat()
    ref = np.column_stack([np.arange(n) / 60.0 + 2.0, np.ones(n), xyzw[:, 3], xyzw[:, :3]])
    ref[10, 1] = 0  # one invalid frame
    return {"t_s": ref[:, 0] + 1e-6, "reference": ref}


def test_the_score_is_zero_on_the_truth_and_a_fitted_heading_comes_off_for_6d():
    seq = _sequence()
    q_ref, ok, _ = tyrex.reference_at(seq)
    assert not ok[9] and not ok[10] and ok[11]  # both frames around a sample must be valid
    assert tyrex.score(q_ref, seq, six_d=True)["error"] < 1e-3
    # a constant rotation about the vertical on the world side: 6-D fits it away, 9-D keeps it (the
    # declination is 1.475°, so 9-D scores ≈ 30° − 1.475°), tilt never sees it
    turn = Rotation.from_euler("z", 30, degrees=True)
    q = (turn * Rotation.from_quat(np.column_stack([q_ref[:, 1:], q_ref[:, 0]]))).as_quat()
    q = np.column_stack([q[:, 3], q[:, :3]])
    assert tyrex.score(q, seq, six_d=True)["error"] < 1e-3
    assert tyrex.score(q, seq, six_d=False)["error"] == pytest.approx(30 - math.degrees(tyrex.DECLINATION_RAD), abs=1e-3)
    assert tyrex.score(q, seq, six_d=False)["tilt"] < 1e-3


def test_folds_hold_out_a_subject_or_a_family_and_the_pick_never_sees_it(tmp_path):
    write_meta(tmp_path, TRIALS)
    seqs = [f"{s}_Nexus5_{d}_{m}" for s in ("Guillaume", "Jakob") for d in ("Dist", "NoDist") for m in ("AR", "Texting")]
    grid = [{}, {"accel_noise_g": 0.06}]
    rng = np.random.default_rng(1)
    scores = {"grids": {"kalman6": grid},
              "tyrex": {"kalman6": {n: list(rng.uniform(2, 9, 2)) for n in seqs}, "vqf6d": {n: [4.0] for n in seqs}},
              "broad": {"kalman6": {n: list(rng.uniform(1, 3, 2)) for n in TRIALS}, "vqf6d": {n: [2.0] for n in TRIALS}}}
    folds = phone_cv.folds(scores, tmp_path)
    assert [f[0] for f in folds[:2]] == ["tyrex Guillaume", "tyrex Jakob"]
    assert all(n.startswith("Jakob") for n in folds[1][1]) and len(folds[1][1]) == 4 and folds[1][2] == []
    assert ("BROAD 28_disturbed_stationary_magnet_A+30_disturbed_stationary_magnet_C", [],
            ["28_disturbed_stationary_magnet_A", "30_disturbed_stationary_magnet_C"]) in folds
    # the held-out scores change nothing in a fold's pick: make Jakob's best point look terrible
    cv = phone_cv.cross_validate(scores, tmp_path, "kalman6")
    before = cv["picks"][1]["pick"]
    for n in seqs:
        if n.startswith("Jakob"):
            scores["tyrex"]["kalman6"][n] = [100.0, 100.0]
    assert phone_cv.cross_validate(scores, tmp_path, "kalman6")["picks"][1]["pick"] == before
    # every recording is held out exactly once, beside VQF
    held = phone_cv.cross_validate(scores, tmp_path, "kalman6")["held_out"]
    assert sorted(held["tyrex"]) == sorted(seqs) and sorted(held["broad"]) == sorted(TRIALS)
    assert held["tyrex"][seqs[0]]["vqf6d"] == 4.0
    report = {"broad_dir": str(tmp_path), "scores": scores,
              "cv": {"kalman6": phone_cv.cross_validate(scores, tmp_path, "kalman6")}}
    md = phone_cv.render(json.loads(json.dumps(report)))
    assert "tyrex clean, Jakob" in md and "BROAD stationary magnet" in md
