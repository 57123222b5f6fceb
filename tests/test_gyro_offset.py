"""Gyro zero-rate offset at rest: streaming estimator, offline estimate, Kalman comparison, persistence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.accelcal import simulate_robot
from studio.calibration.gyro import (
    GyroOffset,
    GyroOffsetEstimator,
    estimate_gyro_offset,
    kalman_gyro_offset_dps,
    offset_difference_dps,
)
from studio.samples import Orientation, Sample

OFFSET = np.array([1.2, -0.7, 2.5])


def _rest(n, rng, t0=0.0, up=(0.0, 0.0, 1.0), noise_dps=0.2):
    return [
        Sample(t_s=t0 + k / 100, accel_g=tuple(np.array(up) + rng.normal(0, 0.001, 3)),
               gyro_dps=tuple(OFFSET + rng.normal(0, noise_dps, 3)))
        for k in range(n)
    ]


def test_streaming_estimate_at_rest_is_the_offset_within_its_noise():
    rng = np.random.default_rng(1)
    est = GyroOffsetEstimator()
    results = [r for s in _rest(400, rng) if (r := est.add(s)) is not None]
    assert len(results) == 1  # first estimate after 3 s of stillness (after the 0.4 s window filled)
    off = results[0]
    assert off.duration_s >= 3.0 and off.n_samples >= 290
    err = np.abs(np.array(off.offset_dps) - OFFSET)
    assert (err < 4 * np.array(off.uncertainty_dps)).all()
    assert np.allclose(off.std_dps, 0.2, rtol=0.2)
    assert est.latest == off


def test_estimate_improves_while_still_and_restarts_on_motion():
    rng = np.random.default_rng(2)
    est = GyroOffsetEstimator()
    out = [r for s in _rest(700, rng) if (r := est.add(s)) is not None]
    assert len(out) == 2 and out[1].n_samples > out[0].n_samples
    moving = Sample(t_s=7.0, accel_g=(0.4, 0.3, 0.7), gyro_dps=(50.0, 0.0, 0.0))
    assert est.add(moving) is None and est.progress == 0.0 and "moving" in est.reason
    assert est.latest == out[1]  # the last estimate survives the motion


def test_slow_tilt_is_not_averaged_as_offset():
    est = GyroOffsetEstimator()
    reasons = set()
    for k in range(600):
        ang = math.radians(0.8 * k / 100)  # 0.8 deg/s: too slow for the window std
        s = Sample(t_s=k / 100, accel_g=(math.sin(ang), 0.0, math.cos(ang)), gyro_dps=(0.0, 0.8 + 1.0, 0.0))
        assert est.add(s) is None
        reasons.add(est.reason)
        assert est.progress < 0.3  # the average keeps restarting
    assert est.latest is None and any("turning slowly" in r for r in reasons)


def test_no_gyro_gives_nothing():
    est = GyroOffsetEstimator()
    for k in range(500):
        assert est.add(Sample(t_s=k / 100, accel_g=(0.0, 0.0, 1.0))) is None
    assert est.latest is None
    res = estimate_gyro_offset([Sample(t_s=0.0, accel_g=(0.0, 0.0, 1.0))])
    assert not res.accepted and "no gyro" in res.reasons[0]


def test_offline_estimate_over_a_multi_position_recording():
    t, accel, gyro, truth = simulate_robot(n_positions=10, seed=4)
    samples = [Sample(t_s=float(a), accel_g=tuple(b), gyro_dps=tuple(c)) for a, b, c in zip(t, accel, gyro)]
    res = estimate_gyro_offset(samples)
    assert res.accepted
    assert np.allclose(res.offset.offset_dps, truth.gyro_offset_dps, atol=0.02)
    assert res.offset.duration_s > 9.0


def test_offline_estimate_rejects_a_moving_recording():
    rng = np.random.default_rng(5)
    samples = [Sample(t_s=k / 100, accel_g=tuple(rng.normal(0, 0.3, 3)), gyro_dps=tuple(rng.normal(0, 30, 3)))
               for k in range(1000)]
    res = estimate_gyro_offset(samples)
    assert not res.accepted and res.offset is None and "still for" in res.reasons[0]


def test_implausible_offset_is_rejected():
    rng = np.random.default_rng(6)
    samples = [Sample(t_s=k / 100, accel_g=(0.0, 0.0, 1.0 + rng.normal(0, 0.001)),
                      gyro_dps=(100.0 + rng.normal(0, 0.1), 0.0, 0.0)) for k in range(600)]
    res = estimate_gyro_offset(samples)
    assert not res.accepted and any("exceeds" in r for r in res.reasons)
    est = GyroOffsetEstimator()
    assert all(est.add(s) is None for s in samples) and "exceeds" in est.reason


def test_kalman_extras_and_difference():
    o = Orientation(0.0, "kalman6", "NED", (1.0, 0, 0, 0), 0, 0, 0, 0, gyro_offset_dps=(1.0, -0.5, 2.4))
    assert kalman_gyro_offset_dps(o) == (1.0, -0.5, 2.4)
    o2 = Orientation(0.0, "kalman9", "NED", (1.0, 0, 0, 0), 0, 0, 0, 0, gyro_offset_dps=(1, 2, 3))
    assert kalman_gyro_offset_dps(o2) == (1.0, 2.0, 3.0)
    bad = Orientation(0.0, "tilt", "NED", (1.0, 0, 0, 0), 0, 0, 0, 0, gyro_offset_dps=("x", 1, 2))
    assert kalman_gyro_offset_dps(bad) is None and kalman_gyro_offset_dps(None) is None
    assert kalman_gyro_offset_dps(Orientation(0.0, "tilt", "NED", (1.0, 0, 0, 0), 0, 0, 0, 0)) is None
    meas = GyroOffset((1.2, -0.7, 2.5), (0.2, 0.2, 0.2), 300, 3.0)
    assert offset_difference_dps(meas, (1.0, -0.5, 2.4)) == pytest.approx((-0.2, 0.2, -0.1))
    assert offset_difference_dps(None, (1.0, 2.0, 3.0)) is None


def test_json_round_trip():
    off = GyroOffset((1.2, -0.7, 2.5), (0.2, 0.21, 0.19), 300, 3.0, 12.5)
    obj = off.to_json()
    assert "gyro_cal = gyro_raw - offset_dps" in obj["convention"]
    assert GyroOffset.from_json(obj) == off
    assert off.apply((1.2, 0.3, 2.5)) == pytest.approx((0.0, 1.0, 0.0))
    with pytest.raises(ValueError):
        GyroOffset.from_json({"offset_dps": [1, 2]})
    with pytest.raises(ValueError):
        GyroOffset.from_json({"offset_dps": [1, 2, "nan"]})
