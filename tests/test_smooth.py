"""The displayed pose between samples (web.smooth): scipy's Slerp is the oracle; the lag never exceeds one period."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from studio.rotations import slerp
from tests.rotation_oracle import angle_deg, rotation, wxyz
from web.smooth import PoseSmoother


def _wxyz(r: Rotation):
    return tuple(wxyz(r))


@pytest.mark.parametrize("seed", range(5))
def test_slerp_matches_scipy(seed):
    rng = np.random.default_rng(seed)
    a, b = Rotation.random(2, random_state=seed)
    oracle = Slerp([0.0, 1.0], Rotation.concatenate([a, b]))
    for f in rng.uniform(0, 1, 8):
        got = rotation(slerp(_wxyz(a), _wxyz(b), float(f)))
        assert (got.inv() * oracle([f])[0]).magnitude() < 1e-9


def test_slerp_takes_the_short_way_when_the_sign_flips():
    a = Rotation.from_euler("z", 10, degrees=True)
    b = Rotation.from_euler("z", 30, degrees=True)
    qb = tuple(-c for c in _wxyz(b))  # the same rotation, the other hemisphere
    mid = rotation(slerp(_wxyz(a), qb, 0.5))
    assert mid.as_euler("zyx", degrees=True)[0] == pytest.approx(20.0, abs=1e-9)


def test_a_25_hz_board_moves_at_the_display_rate_and_is_never_more_than_one_period_behind():
    """A board turning at 90 °/s sends 25 poses a second; the display refreshes at 60 Hz with jittered arrivals."""
    turn_dps, period_s = 90.0, 1.0 / 25.0  # a 25 Hz board
    rng = np.random.default_rng(3)
    smoother = PoseSmoother()
    arrivals = np.arange(50) * period_s + rng.uniform(0, 0.004, 50)  # host arrival, s
    drawn = []
    for now in np.arange(0.0, arrivals[-1], 1.0 / 60.0):
        k = int(np.searchsorted(arrivals, now, side="right")) - 1
        if k < 0:
            continue
        t_board = k * period_s
        q = _wxyz(Rotation.from_euler("z", turn_dps * t_board, degrees=True))
        shown = smoother.pose(q, k + 1, t_board, float(arrivals[k]), float(now))
        yaw = rotation(shown).as_euler("zyx", degrees=True)[0] % 360.0
        newest_deg = (turn_dps * t_board) % 360.0
        behind_deg = (newest_deg - yaw) % 360.0
        assert behind_deg <= turn_dps * period_s + 1e-6  # at most one sample period of turn
        assert 0.0 <= smoother.lag_periods <= 1.0
        drawn.append(yaw)
    steps_deg = np.degrees(np.diff(np.unwrap(np.radians(drawn))))[3:]  # after the first two samples
    # smooth: every refresh moves on (no pose is held while the board turns), by about the turn of one
    # display period (1.5°) rather than by a whole sample's 3.6° every other refresh
    assert np.all(steps_deg > 0.0)
    assert np.median(steps_deg) == pytest.approx(turn_dps / 60.0, rel=0.1)


def test_a_fast_board_shows_its_newest_sample():
    """200 Hz input, 60 Hz display: several samples per refresh; the newest is drawn as it is (no lag)."""
    smoother = PoseSmoother()
    q1 = _wxyz(Rotation.from_euler("x", 5, degrees=True))
    q2 = _wxyz(Rotation.from_euler("x", 9, degrees=True))
    smoother.pose(q1, 10, 0.050, 1.000, 1.001)
    shown = smoother.pose(q2, 13, 0.065, 1.015, 1.017)  # three samples since the last refresh
    assert angle_deg(shown, q2) < 1e-9 and smoother.lag_periods == 0.0


@pytest.mark.parametrize("t_prev, t_new", [(1.0, 1.0), (1.0, 0.5), (1.0, 2.0), (None, 1.0), (1.0, math.nan)])
def test_repeats_clock_steps_long_gaps_and_missing_times_jump_to_the_new_pose(t_prev, t_new):
    smoother = PoseSmoother()
    q1 = _wxyz(Rotation.from_euler("y", 0, degrees=True))
    q2 = _wxyz(Rotation.from_euler("y", 40, degrees=True))
    smoother.pose(q1, 1, t_prev, 0.0, 0.0)
    shown = smoother.pose(q2, 2, t_new, 0.01, 0.011)
    assert angle_deg(shown, q2) < 1e-9


def test_without_arrival_times_the_first_sight_is_the_arrival():
    smoother = PoseSmoother()
    q1 = _wxyz(Rotation.from_euler("z", 0, degrees=True))
    q2 = _wxyz(Rotation.from_euler("z", 8, degrees=True))
    smoother.pose(q1, 1, 0.0, None, 5.0)
    half = smoother.pose(q2, 2, 0.04, None, 5.0)
    assert angle_deg(half, q1) < 1e-9  # seen just now: the sweep starts at the previous pose
    later = smoother.pose(q2, 2, 0.04, None, 5.02)
    assert angle_deg(later, q1) == pytest.approx(4.0, abs=1e-6)
    assert angle_deg(smoother.pose(q2, 2, 0.04, None, 6.0), q2) < 1e-9
