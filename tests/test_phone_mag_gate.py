"""kalman9's magnetic gate on a real phone walk in a clean area (tyrex): the field of a calibrated phone is the one learned, so the magnetometer corrects the heading."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import tyrex
from studio.fusion import KalmanParams, make_estimator
from studio.fusion.frames import enu_quat_from_frame_np

SEQUENCE = "Jakob_Nexus5_NoDist_Texting"  # the walk tests/test_phone_offset.py unpacks already
CUT_S = 40.0  # the first 40 s (≈ 8 k samples): the gate's behaviour shows from the start


@pytest.fixture(scope="module")
def texting(tyrex_walk) -> dict:
    seq = tyrex_walk(SEQUENCE)[1]
    return tyrex.first_seconds(seq, CUT_S)


def test_a_clean_field_is_used_for_the_heading_on_a_walk(texting):
    # the area is magnetically clean (the data's NoDist), but the phone's field, minus Android's hard-iron
    # estimate, swings by 5–10 % in |B| as the phone turns (a calibration residual). The former 5 % / 8°
    # gate (with the 12° heading noise) called that a disturbance 21 % of the time and left the heading on
    # the gyro (4.09° mean error over these 40 s, VQF 9D 2.87°); VQF's 10 % / 10° gate with 24°, the
    # defaults now, never does (3.66°). In the front pocket it was 67 %
    est = make_estimator("kalman9", "Android", params=KalmanParams())
    res = est.update_batch(texting["t_s"], texting["accel_g"], texting["gyro_dps"], texting["mag_ut"])
    assert np.nanmean(res.mag_status.disturbed) < 0.05
    mine = tyrex.score(enu_quat_from_frame_np("Android", res.quat_wxyz), texting, six_d=False)
    vqf = tyrex.score(tyrex.run_vqf(texting, None)["vqf9d"], texting, six_d=False)  # the independent oracle
    assert mine["error"] < 1.4 * vqf["error"]
