"""The gyro's hard-iron estimate finds a known offset on a synthetic tumble and a phone walk, and `fuse --mag-calibration live` hands it over without re-locking."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from benchmarks.tyrex_livecal import error_from
from studio.calibration.gyro_hard_iron import GyroHardIronParams, track_hard_iron
from studio.calibration.live_pass import live_calibration_pass
from studio.fusion.frames import enu_quat_from_frame_np
from studio.fusion.kalman import Kalman9

HARD_IRON_UT = np.array([60.0, -70.0, 410.0])  # the tyrex phone's order of magnitude
EARTH_ENU_UT = np.array([0.0, 23.0, -41.0])  # 47 µT dipping 60° (Grenoble)


def _tumble(axes_weights, seconds=30.0, gyro_hz=200.0, mag_every=4, seed=3):
    """A board turned by smooth rates (rad/s per axis scaled by axes_weights): its gyro (°/s), and a
    magnetometer read every mag_every gyro samples and held in between, from scipy's own rotations."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 1.0 / gyro_hz)
    phase = rng.uniform(0, 2 * np.pi, (3, 2))
    w = np.column_stack([wt * (1.5 * np.sin(0.9 * (i + 1) * t + phase[i, 0]) + np.sin(2.3 * t + phase[i, 1]))
                         for i, wt in enumerate(axes_weights)])
    steps = Rotation.from_rotvec(w[:-1] * np.diff(t)[:, None])
    att = [Rotation.identity()]
    for s in steps:
        att.append(att[-1] * s)  # body → world, the rate held from each sample to the next
    body_field = Rotation.concatenate(att).inv().apply(EARTH_ENU_UT)
    mag = body_field + HARD_IRON_UT + rng.normal(0.0, 0.3, body_field.shape)
    held = (np.arange(len(t)) // mag_every) * mag_every
    return t, np.degrees(w), mag[held]


def test_a_tumble_gives_the_hard_iron_within_a_fraction_of_a_microtesla():
    t, gyro, mag = _tumble((1.0, 1.0, 1.0))
    params = GyroHardIronParams()
    track = track_hard_iron(t, gyro, mag, params)
    assert len(track.rows) == math.ceil(len(t) / 4)  # one per reading, not per held row
    usable = track.usable(params)
    assert usable.any() and t[track.rows[np.argmax(usable)]] < 3.0
    assert np.linalg.norm(track.hard_iron_ut[-1] - HARD_IRON_UT) < 0.5
    assert np.median(track.field_ut[-200:]) == pytest.approx(np.linalg.norm(EARTH_ENU_UT), abs=0.5)


def test_a_turn_about_one_axis_leaves_that_axis_unknown_and_says_so():
    t, gyro, mag = _tumble((0.0, 0.0, 1.0))
    track = track_hard_iron(t, gyro, mag)
    v = track.hard_iron_ut[-1]
    assert np.abs(v[:2] - HARD_IRON_UT[:2]).max() < 0.5  # what the heading needs is found
    assert track.sigma_ut[-1, 2] > 100 * track.sigma_ut[-1, 1]  # the board's z is not, and the figure says it
    assert track.usable(GyroHardIronParams()).any()  # the best two directions are known: usable


SEQUENCE = "Jakob_Nexus5_NoDist_BackPocket"
CUT_S = 45.0


@pytest.fixture(scope="module")
def walk(tyrex_walk) -> dict:
    _, seq = tyrex_walk(SEQUENCE)
    keep = seq["t_s"] < seq["t_s"][0] + CUT_S
    return {k: (v[keep] if isinstance(v, np.ndarray) and len(v) == len(keep) else v) for k, v in seq.items()}


def test_the_live_pass_on_a_phone_walk_is_calibrated_early_and_relocks_once(walk):
    live = live_calibration_pass(walk["t_s"], walk["accel_g"], walk["mag_raw_ut"], gyro_dps=walk["gyro_dps"])
    android = walk["mag_raw_ut"][-1] - walk["mag_ut"][-1]  # the oracle: Android's own hard-iron estimate
    assert live.first_in_use_s < walk["t_s"][0] + 5.0
    assert math.dist(live.calibration.hard_iron_ut, android) < 6.0
    # later estimates are handed over without re-locking the heading (the page's fits re-lock at each)
    assert live.handovers > 5 and len(live.relock_rows) == 1
    est = Kalman9("Android")
    q = est.update_batch(walk["t_s"], walk["accel_g"], walk["gyro_dps"], live.mag_ut,
                         relock_rows=live.relock_rows).quat_wxyz
    assert est.core.locks == 1
    android_cal = Kalman9("Android").update_batch(walk["t_s"], walk["accel_g"], walk["gyro_dps"], walk["mag_ut"])
    start = live.first_in_use_s + 5.0
    mine = error_from(enu_quat_from_frame_np("Android", q), walk, start)
    assert mine < 1.2 * error_from(enu_quat_from_frame_np("Android", android_cal.quat_wxyz), walk, start) + 1.0
