"""The gyro's hard-iron estimate finds a known offset (tumble, phone walk); `fuse --mag-calibration live` re-locks at its first use and once it settled far off."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from benchmarks.tyrex_livecal import error_from
from studio.calibration.gyro_hard_iron import GyroHardIronParams, track_hard_iron
from studio.calibration.live_pass import SettledRelock, live_calibration_pass, page_pass
from studio.fusion.frames import enu_quat_from_frame_np
from studio.fusion.kalman import Kalman9

HARD_IRON_UT = np.array([60.0, -70.0, 410.0])  # the tyrex phone's order of magnitude
EARTH_ENU_UT = np.array([0.0, 23.0, -41.0])  # 47 µT dipping 60° (Grenoble)


def _tumble(axes_weights, seconds=30.0, gyro_hz=200.0, mag_every=4, seed=3, field_ramp=None):
    """A board turned by smooth rates (rad/s per axis scaled by axes_weights): its gyro (°/s), and a
    magnetometer read every mag_every gyro samples and held in between, from scipy's own rotations.
    field_ramp (ENU µT, s): the world field changes linearly by that much over the first that many seconds
    (a walk out of a disturbed spot), then stays."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 1.0 / gyro_hz)
    phase = rng.uniform(0, 2 * np.pi, (3, 2))
    w = np.column_stack([wt * (1.5 * np.sin(0.9 * (i + 1) * t + phase[i, 0]) + np.sin(2.3 * t + phase[i, 1]))
                         for i, wt in enumerate(axes_weights)])
    steps = Rotation.from_rotvec(w[:-1] * np.diff(t)[:, None])
    att = [Rotation.identity()]
    for s in steps:
        att.append(att[-1] * s)  # body → world, the rate held from each sample to the next
    world = np.tile(EARTH_ENU_UT, (len(t), 1))
    if field_ramp is not None:
        world += np.outer(np.clip(t / field_ramp[1], 0.0, 1.0), field_ramp[0])
    body_field = Rotation.concatenate(att).inv().apply(world)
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


def test_an_estimate_that_settles_far_from_the_first_lock_is_locked_once_more():
    # the field changes along the first 4 s: pairs 0.5 s apart see it as turning, so the early V is off
    ramp = (np.array([0.0, 0.0, 60.0]), 4.0)
    t, gyro, mag = _tumble((1.0, 1.0, 1.0), seconds=12.0, field_ramp=ramp)
    accel = np.tile([0.0, 0.0, 1.0], (len(t), 1))  # the page's pass only: the estimate needs no tilt
    live = live_calibration_pass(t, accel, mag, gyro_dps=gyro)
    track = live.gyro_track
    at = np.searchsorted(track.rows, live.relock_rows)
    off = np.linalg.norm(track.hard_iron_ut[at] - HARD_IRON_UT, axis=1)
    assert len(live.relock_rows) == 2 and off[0] > SettledRelock().moved_ut  # the first lock's V is far off
    assert t[live.relock_rows[1]] > ramp[1] and off[1] < 3.0  # the second comes once the field stopped changing
    assert len(live_calibration_pass(t, accel, mag, gyro_dps=gyro, settled=None).relock_rows) == 1
    # without the ramp the first V is right and stays: no second lock
    t, gyro, mag = _tumble((1.0, 1.0, 1.0), seconds=12.0)
    assert len(live_calibration_pass(t, accel, mag, gyro_dps=gyro).relock_rows) == 1


SEQUENCE = "Jakob_Nexus5_NoDist_BackPocket"
CUT_S = 45.0


@pytest.fixture(scope="module")
def walk(tyrex_walk) -> dict:
    _, seq = tyrex_walk(SEQUENCE)
    keep = seq["t_s"] < seq["t_s"][0] + CUT_S
    return {k: (v[keep] if isinstance(v, np.ndarray) and len(v) == len(keep) else v) for k, v in seq.items()}


def test_the_live_pass_on_a_phone_walk_is_calibrated_early_and_relocks_once_more_when_settled(walk):
    page = page_pass(walk["t_s"], walk["accel_g"], walk["mag_raw_ut"])
    live = live_calibration_pass(walk["t_s"], walk["accel_g"], walk["mag_raw_ut"], gyro_dps=walk["gyro_dps"], page=page)
    android = walk["mag_raw_ut"][-1] - walk["mag_ut"][-1]  # the oracle: Android's own hard-iron estimate
    assert live.first_in_use_s < walk["t_s"][0] + 5.0
    assert math.dist(live.calibration.hard_iron_ut, android) < 6.0
    # later estimates are handed over without re-locking the heading (the page's fits re-lock at each),
    # but for one: on this walk the estimate settles more than 4 µT from the V first locked
    assert live.handovers > 5 and len(live.relock_rows) == 2
    assert walk["t_s"][live.relock_rows[0]] == live.first_in_use_s
    assert walk["t_s"][live.relock_rows[1]] - live.first_in_use_s < SettledRelock().within_s
    track = live.gyro_track
    v_first, v_second = track.hard_iron_ut[np.searchsorted(track.rows, live.relock_rows)]
    assert math.dist(v_first, v_second) > SettledRelock().moved_ut
    # without the second lock: once
    once = live_calibration_pass(walk["t_s"], walk["accel_g"], walk["mag_raw_ut"], gyro_dps=walk["gyro_dps"],
                                 settled=None, page=page)
    assert len(once.relock_rows) == 1
    est = Kalman9("Android")
    q = est.update_batch(walk["t_s"], walk["accel_g"], walk["gyro_dps"], live.mag_ut,
                         relock_rows=live.relock_rows).quat_wxyz
    assert est.core.locks == 2
    android_cal = Kalman9("Android").update_batch(walk["t_s"], walk["accel_g"], walk["gyro_dps"], walk["mag_ut"])
    start = live.first_in_use_s + 5.0
    mine = error_from(enu_quat_from_frame_np("Android", q), walk, start)
    assert mine < 1.2 * error_from(enu_quat_from_frame_np("Android", android_cal.quat_wxyz), walk, start) + 1.0
