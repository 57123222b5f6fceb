"""The eCompass on simulator data lands within a few degrees of the truth when the board is still."""

import numpy as np
import pytest

from scipy.spatial.transform import Rotation

from studio import fusion
from studio.samples import Sample
from studio.simulator import BoardParams, SimBoard
from studio.simulator.motion import Still
from tests.rotation_oracle import about, angle_deg, angle_diff_deg, frame_angles_deg, global_to_device, wxyz
from web.pose import board_to_enu

POSES = [  # board → ENU, from scipy
    Rotation.identity(),
    about("z", 90),
    about("z", -135),
    about("x", 30),
    about("z", 40) * about("y", -50),
    about((1, 1, 0), 120),
]


def _calibrated(board: SimBoard, mag_ut) -> tuple:
    p = board.sensor_params
    inv_w = np.linalg.inv(np.array(p.soft_iron))
    return tuple(inv_w @ (np.array(mag_ut) - np.array(p.hard_iron_ut)))


@pytest.mark.parametrize("frame", fusion.FRAMES)
@pytest.mark.parametrize("pose", POSES, ids=lambda r: str(np.round(r.as_rotvec(degrees=True), 1)))
def test_ecompass_matches_truth_when_still(pose, frame):
    board = SimBoard(BoardParams(profile="still", seed=1))
    board.motion = Still(tuple(wxyz(pose)))
    estimator = fusion.make_estimator("ecompass", frame)
    errors, last = [], None
    for reading in board.readings(200):
        # the simulator's truth is the pose asked for (scipy's), and its gravity reading is scipy's too
        assert angle_deg(reading.truth_quat_wxyz, wxyz(pose)) < 1e-6
        assert np.allclose(reading.truth_accel_g, global_to_device(wxyz(pose)) @ (0, 0, 1), atol=1e-9)
        sample = Sample(reading.t_s, accel_g=reading.accel_g, mag_ut=_calibrated(board, reading.mag_ut))
        out = estimator.update(sample)
        if out is not None:
            errors.append(angle_deg(board_to_enu(out), wxyz(pose)))
            last = out
    assert len(errors) > 100
    assert np.median(errors[-50:]) < 3.0
    # the frame's angles are the pose's, by an independent Euler derivation (tests/rotation_oracle.py)
    want = frame_angles_deg(frame, pose)
    got = (last.roll_deg, last.pitch_deg, last.yaw_deg, last.compass_deg)
    locked = abs(pose.as_matrix()[2, 1 if frame != "Android" else 0]) > 0.999  # Euler angles not unique
    if not locked:
        assert np.abs(angle_diff_deg(got, want)).max() < 3.0, (got, want)


def test_ecompass_skips_and_counts_nan_without_poisoning():
    estimator = fusion.make_estimator("ecompass")
    assert estimator.update(Sample(0.0, accel_g=(float("nan"), 0, 1), mag_ut=(20, 0, -40))) is None
    good = estimator.update(Sample(0.01, accel_g=(0, 0, 1), mag_ut=(0, 20, -40)))
    assert good is not None and all(np.isfinite(good.quat_wxyz))
