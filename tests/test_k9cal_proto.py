"""The calibration-refinement prototype (benchmarks/k9cal_proto.py) on a synthetic turning board: a known
residual hard iron must be recovered, and kalman9 on the refined field must follow scipy's rotations."""

import math

import numpy as np
from scipy.spatial.transform import Rotation

from benchmarks import k9cal_proto as proto

RATE_HZ = 100.0
FIELD_UT, DIP_DEG = 45.0, 60.0
RESIDUAL_UT = np.array([6.0, -4.0, 3.0])


def _board(duration_s: float):
    """A board turning about all three of its axes (body rates, °/s), its field with a body-fixed residual."""
    t = np.arange(0.0, duration_s, 1.0 / RATE_HZ)
    rate_dps = np.column_stack([40.0 * np.sin(0.7 * t), 35.0 * np.cos(0.45 * t), 25.0 + 0.0 * t])
    steps = Rotation.from_rotvec(np.radians(rate_dps[:-1]) / RATE_HZ)
    rots = [Rotation.identity()]
    for s in steps:
        rots.append(rots[-1] * s)  # body rates: the step is applied in the board's own frame
    truth = Rotation.concatenate(rots)
    d = math.radians(DIP_DEG)
    world = np.array([0.0, FIELD_UT * math.cos(d), -FIELD_UT * math.sin(d)])  # ENU: north along y, down-dipping
    earth_in_board = truth.inv().apply(world)
    accel_g = truth.inv().apply([0.0, 0.0, 1.0])
    return t, accel_g, rate_dps, earth_in_board, truth


def _error_deg(q_enu: np.ndarray, truth: Rotation) -> np.ndarray:
    assert np.isfinite(q_enu).all()
    est = Rotation.from_quat(np.roll(q_enu, -1, axis=1))
    return np.degrees((est * truth.inv()).magnitude())


def test_the_refinement_recovers_a_body_fixed_residual_and_removes_it_from_the_field():
    t, acc, gyr, earth, _ = _board(40.0)
    field, rows, live = proto.refined_field(t, acc, gyr, earth + RESIDUAL_UT, 60.0)
    assert live.first_in_use_s is not None and live.first_in_use_s < 10.0
    assert len(rows) >= 1 and t[rows[0]] >= live.first_in_use_s - 0.02
    np.testing.assert_allclose(live.calibration.hard_iron_ut, RESIDUAL_UT, atol=0.5)
    late = t > 30.0
    # what the fusion gets is the earth's field in the board's frame: |B| no longer varies with the attitude
    assert np.max(np.linalg.norm(field[late] - earth[late], axis=1)) < 0.8
    raw_norm = np.linalg.norm(earth + RESIDUAL_UT, axis=1)
    assert np.ptp(raw_norm[late]) > 8.0 and np.ptp(np.linalg.norm(field[late], axis=1)) < 1.5


def test_kalman9_on_the_refined_field_follows_the_truth_better_than_on_the_residual_one():
    t, acc, gyr, earth, truth = _board(40.0)
    mag = earth + RESIDUAL_UT
    field, rows, _ = proto.refined_field(t, acc, gyr, mag, 60.0)
    q_res, _ = proto.run_kalman9(t, acc, gyr, mag, "shipped")
    q_ref, _ = proto.run_kalman9(t, acc, gyr, field, "shipped", proto.relocks(rows, "pass"))
    late = t > 30.0
    refined, residual = _error_deg(q_ref[late], truth[late]).mean(), _error_deg(q_res[late], truth[late]).mean()
    assert refined < 1.5
    assert refined < residual


def test_the_sphere_test_keeps_a_true_residual_and_refuses_a_wrong_one():
    t, _, _, earth, _ = _board(40.0)
    # a true body-fixed residual: removing it makes |m| constant, so the refinement is kept (after the first window)
    field, use = proto.guarded_field(t, earth + RESIDUAL_UT, earth, 10.0, 0.2)
    assert use[t > 5.0].all()
    np.testing.assert_allclose(field[t > 5.0], earth[t > 5.0])
    # Android's field is already right and the estimate is wrong by the same vector: |m − V| varies, so it is refused
    field, use = proto.guarded_field(t, earth, earth - RESIDUAL_UT, 10.0, 0.0)
    assert not use.any()
    np.testing.assert_allclose(field, earth)
    # a field whose strength changes with the place (±10 % along the way): the true residual still makes it
    # rounder and is kept, a wrong one (twice the residual) does not and is refused
    place = earth * (1.0 + 0.1 * np.sin(0.2 * t))[:, None]
    _, use = proto.guarded_field(t, place + RESIDUAL_UT, place, 10.0, 0.0)
    assert use[t > 5.0].mean() > 0.9
    _, use = proto.guarded_field(t, place, place - RESIDUAL_UT, 10.0, 0.0)
    assert use.mean() < 0.1


def test_relock_modes():
    rows = np.array([5, 40, 90])
    t = np.arange(100) * 0.5  # rows 5, 40, 90 at 2.5, 20, 45 s
    assert proto.relocks(rows, "pass").tolist() == [5, 40, 90]
    assert proto.relocks(rows, "settled").tolist() == [40, 90]
    assert proto.relocks(rows, "none").tolist() == []
    assert proto.relocks(rows, "early30", t).tolist() == [5, 40]
    assert proto.relocks(rows, "early15", t).tolist() == [5]
    assert proto.relocks(rows, "settled30", t).tolist() == [40]
    pts = proto.grid()
    assert len(pts) == len({proto.key(p) for p in pts})
    assert proto.HEAD_FIELD in pts and all(f in pts for f in proto.HEAD_FIELDS)
