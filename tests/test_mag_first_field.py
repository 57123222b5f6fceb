"""A disturbed first reading does not become the magnetic reference for long: a steady field replaces it after mag_first_field_s."""

from __future__ import annotations

import math

import numpy as np
import pytest

from studio.fusion import KalmanParams
from tests.test_fusion_algorithms import angle_err_deg, run_live, synth

TRUE_FIELD_UT = math.hypot(20, 40)  # synth's earth field


def test_a_field_disturbed_at_the_start_is_replaced_after_the_first_field_time():
    d = synth(16.0, seed=7, rest_s=0.0)  # turning from the first sample
    start = d["t"] < 0.3
    d["mag"][start] *= 1.4  # the board starts beside a magnet: the reference is learnt from a wrong field
    params = KalmanParams()
    assert params.mag_first_field_s == 5.0  # VQF's magNewFirstTime
    _, q, last = run_live("kalman9", d, params=params)
    assert last.mag_status.disturbed is False
    assert last.mag_status.reference_field_ut == pytest.approx(TRUE_FIELD_UT, rel=0.05)
    assert np.nanmax(angle_err_deg(q, d["q"])[d["t"] > 12]) < 3.0
    # without the shorter first-field time the true field counts as a disturbance for mag_new_field_s (20 s)
    _, _, old = run_live("kalman9", d, params=KalmanParams(mag_first_field_s=0.0))
    assert old.mag_status.disturbed is True
    assert old.mag_status.reference_field_ut == pytest.approx(1.4 * TRUE_FIELD_UT, rel=0.05)
