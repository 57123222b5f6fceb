"""kalman9 never says "mag rejected" without saying why, in figures a user can check."""

from __future__ import annotations

import math
import re

import pytest

from studio.fusion import make_estimator
from studio.samples import Sample

FIELD_UT, DIP_DEG = 48.0, 65.0
"""A flat, still board facing north in a 48 µT field dipping 65° (the board's z is up: the field points down and north)."""
EARTH = (FIELD_UT * math.cos(math.radians(DIP_DEG)), 0.0, -FIELD_UT * math.sin(math.radians(DIP_DEG)))


def _run(est, mag_ut, seconds, t0=0.0, rate_hz=100.0):
    out = None
    for i in range(int(seconds * rate_hz)):
        o = est.update(Sample(t_s=t0 + i / rate_hz, accel_g=(0.0, 0.0, 1.0), gyro_dps=(0.0, 0.0, 0.0), mag_ut=mag_ut))
        out = o or out
    return out


def test_a_field_twenty_times_too_strong_is_rejected_with_its_figures():
    est = make_estimator("kalman9", "NED")
    settled = _run(est, EARTH, 5.0)
    assert not settled.mag_status.disturbed and settled.mag_status.reason == ""
    strong = tuple(20 * v for v in EARTH)
    o = _run(est, strong, 0.5, t0=5.0)
    assert o.mag_status.disturbed
    reason = o.mag_status.reason
    assert "|B| is 960.0 µT" in reason and "48.0 µT" in reason, reason
    assert "the field dips" not in reason, "the dip did not change, so it is not named"


def test_a_tilted_field_names_the_dip():
    est = make_estimator("kalman9", "NED")
    _run(est, EARTH, 5.0)
    dip = math.radians(20.0)  # the same strength, dipping 20° instead of 65°
    o = _run(est, (FIELD_UT * math.cos(dip), 0.0, -FIELD_UT * math.sin(dip)), 0.5, t0=5.0)
    assert o.mag_status.disturbed
    reason = o.mag_status.reason
    assert "the field dips 20.0° where the field learned dips 65.0°" in reason and "|B|" not in reason, reason


def test_the_reason_says_how_a_new_field_is_taken_and_counts_the_turning():
    est = make_estimator("kalman9", "NED")
    _run(est, EARTH, 5.0)
    strong = tuple(1.3 * v for v in EARTH)
    still = _run(est, strong, 3.0, t0=5.0)  # the board lies still in a 30 % stronger field
    assert "turn it" in still.mag_status.reason
    assert "20 s of turning faster than 20 °/s" in still.mag_status.reason
    assert "0 s so far" in still.mag_status.reason, "lying still does not count"
    # turning about the vertical at 45 °/s in that field (readings consistent with the rotation): time counts
    rate_hz, w_dps, t0, out = 100.0, 45.0, 8.0, None
    for i in range(int(5.0 * rate_hz)):
        yaw = math.radians(w_dps * i / rate_hz)
        # NED board turned clockwise (seen from above) by yaw: the field in board axes turns the other way
        bx = strong[0] * math.cos(yaw)
        by = -strong[0] * math.sin(yaw)
        o = est.update(Sample(t_s=t0 + i / rate_hz, accel_g=(0.0, 0.0, 1.0), gyro_dps=(0.0, 0.0, w_dps),
                              mag_ut=(bx, by, strong[2])))
        out = o or out
    assert out.mag_status.disturbed
    assert "4 s so far" in out.mag_status.reason or "5 s so far" in out.mag_status.reason, \
        out.mag_status.reason


def test_a_rejection_during_a_fast_turn_says_the_board_turns_fast():
    est = make_estimator("kalman9", "NED")
    _run(est, EARTH, 5.0)
    rate_hz, w_dps, out = 100.0, 300.0, None
    strong = tuple(1.2 * v for v in EARTH)  # 20 % too strong while the board spins about the vertical
    for i in range(int(2.0 * rate_hz)):
        yaw = math.radians(w_dps * i / rate_hz)
        o = est.update(Sample(t_s=5.0 + i / rate_hz, accel_g=(0.0, 0.0, 1.0), gyro_dps=(0.0, 0.0, w_dps),
                              mag_ut=(strong[0] * math.cos(yaw), -strong[0] * math.sin(yaw), strong[2])))
        out = o or out
    assert out.flags.fast_rotation is True
    assert out.kalman.turn_rate_dps == pytest.approx(300.0, rel=0.05)  # a 0.5 s low-pass after 2 s: 98 %
    assert out.mag_status.disturbed
    said = re.search(r"while the board turns fast \((\d+) °/s\)", out.mag_status.reason)
    assert said and abs(int(said.group(1)) - 300) <= 15, out.mag_status.reason
    # still again: the reason no longer speaks of turning
    still = _run(est, strong, 3.0, t0=7.0)
    assert still.flags.fast_rotation is False and "turns fast" not in still.mag_status.reason
