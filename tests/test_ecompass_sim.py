"""The eCompass on simulator data lands within a few degrees of the truth when the board is still."""

import numpy as np
import pytest

from studio import fusion
from studio import quaternion as quat
from studio.samples import Sample
from studio.simulator import BoardParams, SimBoard
from studio.simulator.motion import Still
from web.pose import board_to_enu

POSES = [
    quat.IDENTITY,
    quat.from_axis_angle((0, 0, 1), 90),
    quat.from_axis_angle((0, 0, 1), -135),
    quat.from_axis_angle((1, 0, 0), 30),
    quat.multiply(quat.from_axis_angle((0, 0, 1), 40), quat.from_axis_angle((0, 1, 0), -50)),
    quat.from_axis_angle((1, 1, 0), 120),
]


def _calibrated(board: SimBoard, mag_ut) -> tuple:
    p = board.sensor_params
    inv_w = np.linalg.inv(np.array(p.soft_iron))
    return tuple(inv_w @ (np.array(mag_ut) - np.array(p.hard_iron_ut)))


@pytest.mark.parametrize("frame", fusion.FRAMES)
@pytest.mark.parametrize("pose", POSES)
def test_ecompass_matches_truth_when_still(pose, frame):
    board = SimBoard(BoardParams(profile="still", seed=1))
    board.motion = Still(pose)
    estimator = fusion.make_estimator("ecompass", frame)
    errors = []
    for reading in board.readings(200):
        sample = Sample(reading.t_s, accel_g=reading.accel_g, mag_ut=_calibrated(board, reading.mag_ut))
        out = estimator.update(sample)
        if out is not None:
            errors.append(quat.angle_between_deg(board_to_enu(out), reading.truth_quat_wxyz))
    assert len(errors) > 100
    assert np.median(errors[-50:]) < 3.0


def test_ecompass_skips_and_counts_nan_without_poisoning():
    estimator = fusion.make_estimator("ecompass")
    assert estimator.update(Sample(0.0, accel_g=(float("nan"), 0, 1), mag_ut=(20, 0, -40))) is None
    good = estimator.update(Sample(0.01, accel_g=(0, 0, 1), mag_ut=(0, 20, -40)))
    assert good is not None and all(np.isfinite(good.quat_wxyz))
