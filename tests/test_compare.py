"""Two boards on one rig: the mounting rotation is recovered, and B aligned to A matches A."""

import math

import numpy as np
import pytest

from studio.compare import aligned, estimate_mounting, pair_by_time, wrap_deg
from studio.simulator import BoardParams, SimBoard
from studio.transports.sim import mount_quat
from tests.rotation_oracle import angle_deg


def _rig(mount, seconds=40.0, rate_hz=100.0, jitter_us=0.0):
    a = SimBoard(BoardParams(seed=21, rate_hz=rate_hz, jitter_us=jitter_us))
    b = SimBoard(BoardParams(seed=21, rate_hz=rate_hz, jitter_us=jitter_us, mount_wxyz=mount, noise_seed=99,
                             sensors=a.sensor_params.__class__(accel_offset_g=(-0.03, 0.02, 0.015),
                                                              gyro_bias_dps=(-1.5, 2.0, 0.7))))
    n = a.duration_samples(seconds)
    return a.readings(n), b.readings(n)


def _arrays(readings):
    t = np.array([r.t_us for r in readings]) * 1e-6
    return t, np.array([r.gyro_dps for r in readings]), np.array([r.accel_g for r in readings])


@pytest.mark.parametrize("ypr", [(30.0, 0.0, 0.0), (-120.0, 35.0, 10.0), (179.0, -80.0, 45.0), (0.0, 0.0, 0.0)])
def test_the_mounting_rotation_is_recovered_within_half_a_degree(ypr):
    mount = mount_quat(*ypr)
    ra, rb = _rig(mount)
    est = estimate_mounting(*_arrays(ra), *_arrays(rb))
    assert est.ok, est.reasons
    assert angle_deg(est.quat_wxyz, mount) < 0.5
    assert est.residual_deg < 5.0


def test_jittered_clocks_still_pair_and_recover_the_mount():
    mount = mount_quat(45.0, 10.0, -20.0)
    ra, rb = _rig(mount, jitter_us=300.0)
    est = estimate_mounting(*_arrays(ra), *_arrays(rb))
    assert angle_deg(est.quat_wxyz, mount) < 0.5


def test_b_aligned_with_the_estimate_matches_a():
    mount = mount_quat(60.0, -15.0, 5.0)
    ra, rb = _rig(mount, seconds=20)
    est = estimate_mounting(*_arrays(ra), *_arrays(rb))
    errors = [angle_deg(aligned(b.truth_quat_wxyz, est), a.truth_quat_wxyz) for a, b in zip(ra, rb)]
    assert max(errors) < 0.5


def test_still_boards_or_too_few_pairs_are_refused_with_a_reason():
    t = np.arange(20) * 0.01
    still = np.zeros((20, 3))
    est = estimate_mounting(t, still, still + [0, 0, 1], t + 1.0, still, still + [0, 0, 1])
    assert not est.ok and "usable sample pairs" in est.reasons[0]


def test_pairing_keeps_only_close_samples():
    ia, ib = pair_by_time(np.array([0.0, 0.01, 0.02, 0.5]), np.array([0.001, 0.0195, 0.03]), 0.004)
    assert list(ia) == [0, 2] and list(ib) == [0, 1]


def test_wrap():
    assert wrap_deg(190.0) == pytest.approx(-170.0)
    assert wrap_deg(-180.0) == pytest.approx(-180.0)
    assert math.isclose(float(wrap_deg(359.0)), -1.0)
