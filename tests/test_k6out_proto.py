"""The output tilt stage prototype (benchmarks/k6out_proto.py) on synthetic motion: scipy's rotations as the truth."""

import math

import numpy as np
from scipy.spatial.transform import Rotation

from benchmarks import k6out_proto as proto
from tests.test_tilt_stage import RATE_HZ, _rot, _tilt_deg, _turning, _wxyz


def test_the_tilt_relaxes_to_the_truth_with_the_stated_time_constant():
    t, truth, acc, gyr = _turning(12.0)
    tau_s = 2.0
    start = Rotation.from_rotvec([math.radians(10.0), 0.0, 0.0]) * truth[0]  # 10° off about a world-horizontal axis
    q = proto.tilt_stage(t, acc, gyr, np.zeros_like(gyr), _wxyz(start), tau_s, 3.0)
    err = _tilt_deg(q, truth)
    assert abs(err[0] - 10.0) < 1e-6
    # first order: 10°·exp(−t/τ), whatever the low-pass (gravity stands still in the low-pass's frame)
    for s in (1.0, 2.0, 4.0, 8.0):
        i = int(round(s * RATE_HZ))
        assert abs(err[i] - 10.0 * math.exp(-t[i] / tau_s)) < 0.01, (s, err[i])


def test_the_filters_offset_estimate_is_taken_off_the_gyro():
    t, truth, acc, gyr = _turning(6.0)
    off = np.tile([1.5, -0.8, 2.0], (len(t), 1))
    clean = proto.tilt_stage(t, acc, gyr, np.zeros_like(gyr), _wxyz(truth[0]), 3.0, 3.0)
    offset = proto.tilt_stage(t, acc, gyr + off, off, _wxyz(truth[0]), 3.0, 3.0)
    np.testing.assert_allclose(offset, clean, atol=1e-9)
    assert np.max(_tilt_deg(clean, truth)) < 1e-6
    # not told about the offset, the strapdown frame turns away and the tilt is pulled off the truth
    blind = proto.tilt_stage(t, acc, gyr + off, np.zeros_like(gyr), _wxyz(truth[0]), 3.0, 3.0)
    assert np.max(_tilt_deg(blind, truth)) > 0.5


def test_a_shaking_board_is_low_passed_and_a_short_time_constant_lets_it_through():
    t, truth, acc, gyr = _turning(30.0)
    shake_g = 0.3 * np.column_stack([np.sin(2 * np.pi * 1.0 * t), np.zeros_like(t), np.zeros_like(t)])  # 1 Hz, world x
    acc = acc + truth.inv().apply(shake_g)
    late = t > 20.0
    slow = _tilt_deg(proto.tilt_stage(t, acc, gyr, np.zeros_like(gyr), _wxyz(truth[0]), 3.0, 3.0), truth)
    fast = _tilt_deg(proto.tilt_stage(t, acc, gyr, np.zeros_like(gyr), _wxyz(truth[0]), 0.1, 0.1), truth)
    # two first-order lags at 1 Hz: 0.3 g / |1 + jωτ|² ≈ 0.048° at τ = 3 s; ≈ 12° at τ = 0.1 s
    assert np.max(slow[late]) < 0.1
    assert np.max(fast[late]) > 5.0


def test_the_output_keeps_the_filters_heading_and_takes_the_stages_tilt():
    t, truth, acc, gyr = _turning(20.0)
    heading = Rotation.from_rotvec(np.column_stack([np.zeros_like(t), np.zeros_like(t), np.radians(40.0 + 2.0 * t)]))
    tilt_off = Rotation.from_rotvec([math.radians(4.0), math.radians(-3.0), 0.0])
    q_filter = _wxyz(heading * tilt_off * truth)  # a filter with a heading error and a tilt error
    out = proto.stage_output(t, acc, gyr, np.zeros_like(gyr), q_filter, 1.5, 1.5, q_init=_wxyz(truth[0]))
    q_t = proto.tilt_stage(t, acc, gyr, np.zeros_like(gyr), _wxyz(truth[0]), 1.5, 1.5)
    # out and the filter differ by a rotation about a horizontal axis only: no heading between them
    d = (_rot(out) * _rot(q_filter).inv()).as_rotvec()
    assert np.max(np.abs(d[:, 2])) < 1e-9
    # out's vertical (its tilt) is the stage's
    assert np.max(_tilt_deg(out, _rot(q_t))) < 1e-6
    # the stage's tilt is the truth's here, so the output is the truth turned by the filter's heading error alone
    e = (_rot(out) * (heading * truth).inv()).magnitude()
    assert np.degrees(np.max(e)) < 1e-5


def test_the_stage_is_causal():
    t, truth, acc, gyr = _turning(5.0)
    rng = np.random.default_rng(3)
    acc = acc + 0.05 * rng.standard_normal(acc.shape)
    q_filter = _wxyz(truth)
    full = proto.stage_output(t, acc, gyr, np.zeros_like(gyr), q_filter, 3.0, 3.0)
    part = proto.stage_output(t[:200], acc[:200], gyr[:200], np.zeros((200, 3)), q_filter[:200], 3.0, 3.0)
    np.testing.assert_array_equal(full[:200], part)


def test_the_stages_own_offset_learns_what_the_filter_left_in_the_gyro():
    t, truth, acc, gyr = _turning(200.0)
    left = np.tile([0.6, -0.4, 0.3], (len(t), 1))  # an offset the filter did not learn
    none = np.zeros_like(gyr)
    without = _tilt_deg(proto.tilt_stage(t, acc, gyr + left, none, _wxyz(truth[0]), 2.0, 1.5, 0.0, 1.0, 1), truth)
    with_own = _tilt_deg(proto.tilt_stage(t, acc, gyr + left, none, _wxyz(truth[0]), 2.0, 1.5, 5.0, 1.0, 1), truth)
    late = t > 150.0
    assert np.mean(with_own[late]) < 0.5 * np.mean(without[late])


def test_two_low_pass_sections_attenuate_a_swing_more_than_one():
    t, truth, acc, gyr = _turning(30.0)
    shake_g = 0.3 * np.column_stack([np.sin(2 * np.pi * 1.0 * t), np.zeros_like(t), np.zeros_like(t)])
    acc = acc + truth.inv().apply(shake_g)
    late = t > 20.0
    one, two = (_tilt_deg(proto.tilt_stage(t, acc, gyr, np.zeros_like(gyr), _wxyz(truth[0]), 0.3, 1.0, 0.0, 1.0, k),
                          truth)[late].max() for k in (1, 2))
    # at 1 Hz: 1/|1 + jω·1 s| ≈ 0.16 against 1/|1 + jω·0.5 s|² ≈ 0.092
    assert two < 0.7 * one
