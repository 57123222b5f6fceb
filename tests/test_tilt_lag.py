"""The tilt rows' lag model (`kalman_lag`): its lag matrix against scipy's Butterworth on the integrated attitude, its units, its validation, and kalman9's tilt on a real phone walk."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks import tyrex
from studio.fusion import KalmanParams, make_estimator
from studio.fusion.frames import enu_quat_from_frame_np
from studio.fusion.kalman_lag import LAG_STATES, lag_rotate, lag_step
from studio.rotations import quat_from_rotvec, quat_to_matrix
from tests.test_kalman_compiled import walk as back_pocket  # noqa: F401 (a fixture: Jakob's back-pocket walk, 45 s)

T = 0.025


def _coeffs(tau_s: float) -> tuple[float, float, float]:
    # the oracle's own design: scipy's second-order Butterworth at VQF's cut-off √2/(2π·τ)
    from scipy.signal import butter

    b, a = butter(2, math.sqrt(2.0) / (2.0 * math.pi * tau_s), fs=1.0 / T)
    return b[0] / a[0], a[1] / a[0], a[2] / a[0]


def _run(ms, tau_s):
    b0, a1, a2 = _coeffs(tau_s)
    z, h = [0.0] * LAG_STATES, [0.0] * 9
    out = []
    for j, m in enumerate(ms):
        lag_step(z, m, T, b0, a1, a2, j == 0, h)
        out.append(np.array(h).reshape(3, 3))
    return out


def test_the_lag_matrix_is_the_integrated_attitude_minus_its_low_pass():
    # the oracle: A(t) = Σ R·T over the periods, low-passed by scipy's lfilter from its steady state
    from scipy.signal import butter, lfilter, lfilter_zi

    tau_s = 2.0
    from scipy.spatial.transform import Rotation

    ms = [tuple(map(tuple, r)) for r in Rotation.random(600, random_state=4).as_matrix()]  # any attitudes
    ours = np.array(_run(ms, tau_s))
    steps = np.array(ms) * T
    A = np.cumsum(steps, axis=0) - steps[0]  # A at the first period is the reference: 0
    b, a = butter(2, math.sqrt(2.0) / (2.0 * math.pi * tau_s), fs=1.0 / T)
    flat = A.reshape(len(A), 9)
    lp = np.column_stack([lfilter(b, a, flat[:, i], zi=lfilter_zi(b, a) * flat[0, i])[0] for i in range(9)])
    ref = (flat - lp).reshape(-1, 3, 3)
    assert np.abs(ours - ref).max() < 1e-12
    assert np.abs(ref).max() > 0.3  # not a comparison of zeros


@pytest.mark.parametrize("tau_s", [1.5, 3.0])
def test_a_still_board_lags_by_the_time_constant_in_seconds(tau_s):
    # a second-order Butterworth's group delay at DC is √2/ω_c = τ: an offset error δb (rad/s) reads as τ·R·δb
    r = quat_to_matrix(quat_from_rotvec(0.3, -0.2, 1.0))
    h = _run([r] * int(12 * tau_s / T), tau_s)[-1]
    assert h == pytest.approx(tau_s * np.array(r), rel=1e-3, abs=1e-6)  # the bilinear design: 5e-5 short


def test_the_states_move_with_a_correction():
    r = quat_to_matrix(quat_from_rotvec(0.0, 0.1, 0.4))
    z = list(np.random.default_rng(1).normal(size=LAG_STATES))
    before = np.array(z).reshape(2, 3, 3)
    lag_rotate(z, r)
    assert np.array(z).reshape(2, 3, 3) == pytest.approx(np.array(r) @ before, abs=1e-15)


@pytest.mark.parametrize("field", ["kalman6_lag_lpf_s", "kalman9_lag_lpf_s"])
@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_a_lag_time_constant_must_be_a_finite_non_negative_time(field, bad):
    with pytest.raises(ValueError, match=field):
        KalmanParams(**{field: bad})


def test_a_tiny_lag_time_constant_passes_the_reading_through_and_stays_finite():
    # a cut-off past the period's Nyquist rate: the low-pass passes the reading through, so there is no lag
    from tests.test_fusion_algorithms import synth

    d = synth(20.0, seed=1)
    for alg in ("kalman6", "kalman9"):
        est = make_estimator(alg, "Android", params=KalmanParams(**{f"{alg}_lag_lpf_s": 0.001}))
        res = est.update_batch(d["t"], d["acc"], d["gyr"], d["mag"])
        assert np.isfinite(res.quat_wxyz[200:]).all()
        assert est.core.lag_h == [0.0] * 9


def _tilt_deg(seq: dict, params: KalmanParams) -> float:
    res = make_estimator("kalman9", "Android", params=params).update_batch(
        seq["t_s"], seq["accel_g"], seq["gyro_dps"], seq["mag_ut"])
    return tyrex.score(enu_quat_from_frame_np("Android", res.quat_wxyz), seq, six_d=False)["tilt"]


def test_kalman9_tilt_on_a_walking_phone_is_near_vqfs(back_pocket):
    # a phone in a back pocket, walking: read as a current tilt, the low-passed accelerometer showed the
    # offset error late and kalman9's tilt was 3.50° over these 45 s, VQF's 1.60° (2.2×); with the lag in H
    # (the defaults, τ = 2 s) 1.98° (1.24×)
    vqf = tyrex.score(tyrex.run_vqf(back_pocket, None)["vqf9d"], back_pocket, six_d=False)["tilt"]  # the oracle
    assert _tilt_deg(back_pocket, KalmanParams()) < 1.35 * vqf
    assert _tilt_deg(back_pocket, KalmanParams(kalman9_lag_lpf_s=0.0)) > 1.8 * vqf  # the walk shows the effect
