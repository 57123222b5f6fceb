"""The heading-offset prototype (benchmarks/k9head_proto.py) on synthetic turns: scipy's rotations as the truth."""

import math

import numpy as np
from scipy.spatial.transform import Rotation

from benchmarks import k9head_proto as proto

RATE_HZ = 100.0
FIELD_UT, DIP_DEG = 48.0, 60.0


def _wxyz(r: Rotation) -> np.ndarray:
    return np.roll(r.as_quat(), 1, axis=1)


def _about_z(angle_rad) -> Rotation:
    a = np.asarray(angle_rad, dtype=float)
    return Rotation.from_rotvec(np.column_stack([np.zeros_like(a), np.zeros_like(a), a]))


def _walk(duration_s: float, error_deg, field_scale=None, field_turn_deg=None):
    """A board turning at 30 °/s about the vertical, tilted 10°, in a field of 48 µT dipping 60°; q6 is the
    truth with a heading error error_deg(t) (what the filter's δ must undo). field_scale / field_turn_deg(t):
    a disturbance, the field's magnitude scaled and its direction turned about the vertical."""
    t = np.arange(0.0, duration_s, 1.0 / RATE_HZ)
    truth = _about_z(np.radians(30.0 * t)) * Rotation.from_euler("x", 10.0, degrees=True)
    d = math.radians(DIP_DEG)
    world = np.tile([0.0, FIELD_UT * math.cos(d), -FIELD_UT * math.sin(d)], (len(t), 1))
    if field_turn_deg is not None:
        world = _about_z(np.radians(field_turn_deg(t))).apply(world)
    if field_scale is not None:
        world = world * field_scale(t)[:, None]
    mag = truth.inv().apply(world)
    q6 = _about_z(-np.radians(error_deg(t))) * truth
    gyr = np.tile([0.0, 0.0, 30.0], (len(t), 1))
    return t, {"t": t, "q6": _wxyz(q6), "mag": mag, "gyr": gyr, "d9": np.zeros(len(t)), "q9": _wxyz(q6)}, truth


def _heading_error_deg(z, delta, truth) -> np.ndarray:
    out = Rotation.from_quat(np.roll(proto.apply_delta(z["q6"], delta), -1, axis=1))
    e = (out * truth.inv()).as_rotvec()
    return np.degrees(e[:, 2])


def test_a_drifting_heading_lags_by_drift_times_tau_and_the_rate_state_removes_the_lag():
    drift_dps = 0.2
    t, z, truth = _walk(400.0, lambda t: 40.0 + drift_dps * t)
    p = proto.DEFAULT_POINT | {"tau_s": 9.0}
    err = _heading_error_deg(z, proto.offsets(z, p), truth)
    # a first-order follower of a ramp lags by rate × τ (1.8° here); its sign: δ trails the growing error
    assert abs(np.mean(err[(t > 60) & (t < 120)]) + drift_dps * 9.0) < 0.05
    err = _heading_error_deg(z, proto.offsets(z, p | {"rate_tau_s": 20.0}), truth)
    assert np.max(np.abs(err[t > 350])) < 0.1


def test_a_disturbed_field_is_not_followed_and_the_heading_coasts():
    jump = lambda t: np.where((t > 30) & (t < 45), 1.5, 1.0)  # |B| 50 % up for 15 s
    turn = lambda t: np.where((t > 30) & (t < 45), 40.0, 0.0)  # and its heading 40° off
    t, z, truth = _walk(80.0, lambda t: 20.0 + 0.0 * t, field_scale=jump, field_turn_deg=turn)
    p = proto.DEFAULT_POINT | {"tau_s": 9.0, "new_field_s": 1000.0}  # never adopted as a new place
    err = _heading_error_deg(z, proto.offsets(z, p), truth)
    held = (t > 30) & (t < 45)
    # the |B| judged is low-passed over 0.5 s, so the gate closes ~0.1 s late: < 0.1 s × 40° / 9 s of pull
    assert np.max(np.abs(err[held])) < 0.6
    assert np.max(np.abs(err[t > 70])) < 0.1  # and the heading is back on the field after it
    ungated = _heading_error_deg(z, proto.offsets(z, p | {"gate": "none"}), truth)
    assert np.max(np.abs(ungated[held])) > 20.0  # the same field without the gate does pull the heading


def test_the_coast_follows_kalman9s_heading_increments():
    jump = lambda t: np.where(t > 20, 1.5, 1.0)  # disturbed from 20 s on (until the coast limit, 60 s)
    t, z, truth = _walk(50.0, lambda t: np.zeros_like(t), field_scale=jump)
    q9 = _about_z(np.radians(0.5 * t)) * Rotation.from_quat(np.roll(z["q6"], -1, axis=1))
    z["q9"] = _wxyz(q9)  # kalman9's heading turns away from kalman6's at 0.5 °/s
    p = proto.DEFAULT_POINT | {"tau_s": 9.0, "coast_k9": 1.0, "new_field_s": 1000.0}
    delta = np.degrees(proto.offsets(z, p))
    moved = delta[t > 45].mean() - delta[(t > 19.5) & (t < 20.0)].mean()
    assert abs(moved - 0.5 * (t[t > 45].mean() - 20.0)) < 0.15
    still = np.degrees(proto.offsets(z, p | {"coast_k9": 0.0}))  # kalman6's own coast: δ holds
    assert abs(still[t > 45].mean() - still[(t > 19.5) & (t < 20.0)].mean()) < 0.05


def test_the_averaged_start_does_not_take_one_readings_heading():
    wobble = lambda t: 15.0 * np.cos(2.0 * math.pi * 3.0 * t)  # the field's heading swings ±15° at 3 Hz
    t, z, truth = _walk(4.0, lambda t: np.zeros_like(t), field_turn_deg=wobble)
    p = proto.DEFAULT_POINT | {"tau_s": 9.0}
    window = (t > 2.0) & (t < 3.0)
    first = _heading_error_deg(z, proto.offsets(z, p), truth)
    mean = _heading_error_deg(z, proto.offsets(z, p | {"init_mean": 1.0}), truth)
    assert abs(np.mean(first[window])) > 8.0  # 15° from the first reading, decaying over τ: 15·e^(−2.5/9) ≈ 11°
    assert abs(np.mean(mean[window])) < 1.0
