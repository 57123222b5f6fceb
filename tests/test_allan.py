"""Overlapping Allan deviation and the IEEE Std 952 figures read off it, against known noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from studio.analysis.allan import FLICKER_FLOOR, AllanParams, allan_deviation, allan_figures, tau_grid


def still_gyro(seed: int, rate_hz: float, seconds: float, density_dps_rthz: float, walk_dps_rts: float,
               axes: int = 1) -> np.ndarray:
    """The simulator's gyro model, vectorised: white noise of one-sided density D (σ = D·√(fs/2)) plus a
    bias random walk with steps N(0, K/√fs) per sample (studio.simulator.sensors)."""
    rng = np.random.default_rng(seed)
    n = int(rate_hz * seconds)
    white = rng.normal(0.0, density_dps_rthz * math.sqrt(rate_hz / 2.0), (n, axes))
    walk = np.cumsum(rng.normal(0.0, walk_dps_rts / math.sqrt(rate_hz), (n, axes)), axis=0)
    return white + walk + 0.7  # a constant bias must change nothing


def naive_oadev(y: np.ndarray, rate_hz: float, m: int) -> float:
    """Textbook overlapping ADEV from cluster averages, written independently of the cumulative-sum form."""
    n = len(y)
    means = np.array([y[k:k + m].mean() for k in range(n - m + 1)])
    d = means[m:] - means[:-m]
    return math.sqrt(0.5 * np.mean(d * d))


def test_matches_a_direct_cluster_average_implementation():
    y = np.random.default_rng(4).normal(size=700) + np.linspace(0, 3, 700)
    taus, adev = allan_deviation(y, 50.0, taus=[0.02, 0.1, 0.5, 2.0])
    assert list(np.round(taus * 50).astype(int)) == [1, 5, 25, 100]
    for tau, value in zip(taus, adev):
        assert value == pytest.approx(naive_oadev(y, 50.0, int(round(tau * 50))), rel=1e-9)


def test_white_noise_follows_sigma_over_root_tau():
    fs, sigma = 100.0, 0.3
    y = np.random.default_rng(1).normal(0.0, sigma, 200_000)
    taus, adev = allan_deviation(y, fs, taus=[0.01, 0.1, 1.0, 10.0])
    expected = sigma / np.sqrt(fs * taus)
    assert np.all(np.abs(adev / expected - 1) < 0.05)


def test_big_offset_does_not_eat_precision():
    y = np.random.default_rng(2).normal(0.0, 2.0, 50_000)
    _, a = allan_deviation(y, 100.0)
    _, b = allan_deviation(y + 101325.0, 100.0)
    np.testing.assert_allclose(a, b, rtol=1e-6)


def test_multi_axis_shape_and_independence():
    y = np.random.default_rng(3).normal(size=(20_000, 3)) * [1.0, 2.0, 4.0]
    taus, adev = allan_deviation(y, 100.0)
    assert adev.shape == (len(taus), 3)
    short = taus <= 1.0  # long τ average too few clusters for a tight ratio
    np.testing.assert_allclose(adev[short, 1] / adev[short, 0], 2.0, rtol=0.1)
    _, single = allan_deviation(y[:, 2], 100.0, taus=taus)
    np.testing.assert_allclose(single, adev[:, 2])


def test_tau_grid_is_log_spaced_whole_samples_up_to_a_tenth():
    taus = tau_grid(180_000, 100.0)
    m = taus * 100
    np.testing.assert_allclose(m, np.round(m))
    assert m[0] == 1 and m[-1] == pytest.approx(18_000, rel=0.01)
    assert np.all(np.diff(taus) > 0)
    per_decade = len(taus) / math.log10(m[-1])
    assert 8 <= per_decade <= 11
    assert len(tau_grid(2, 100.0)) == 0


def test_taus_out_of_range_are_dropped():
    taus, adev = allan_deviation(np.arange(10.0), 1.0, taus=[0.2, 1.0, 4.0, 5.0, 100.0])
    assert list(taus) == [1.0, 4.0]
    assert len(adev) == 2


@pytest.mark.parametrize("seed", [11, 12])
def test_recovers_arw_rate_random_walk_and_the_minimum(seed):
    fs, density, walk = 100.0, 0.025, 0.02  # FXAS21002's 25 mdps/√Hz, and a strong bias walk
    y = still_gyro(seed, fs, 1800.0, density, walk)
    taus, adev = allan_deviation(y[:, 0], fs)
    f = allan_figures(taus, adev)
    n_true = density / math.sqrt(2.0)  # IEEE N for one-sided density D
    assert f.random_walk == pytest.approx(n_true, rel=0.10)
    assert 60 * f.random_walk == pytest.approx(60 * n_true, rel=0.10)  # °/√h
    assert f.rate_random_walk == pytest.approx(walk, rel=0.10)
    # White + random walk: σ² = N²/τ + K²τ/3, whose minimum is √(2NK/√3) at τ = √3·N/K.
    sigma_min = math.sqrt(2 * n_true * walk / math.sqrt(3))
    assert f.bias_instability == pytest.approx(sigma_min / FLICKER_FLOOR, rel=0.10)
    assert f.bias_instability_tau_s == pytest.approx(math.sqrt(3) * n_true / walk, rel=0.5)
    assert not f.bias_instability_at_edge
    lo, hi = f.random_walk_fit_s
    assert lo == pytest.approx(0.01) and hi < f.bias_instability_tau_s


def test_random_walk_is_the_fit_line_at_one_second_not_the_raw_point():
    # 60 s at 100 Hz with a bias walk so strong that σ(1 s) is already bent up by it.
    fs, density, walk = 100.0, 0.025, 0.2
    y = still_gyro(5, fs, 600.0, density, walk)[:, 0]
    taus, adev = allan_deviation(y, fs)
    f = allan_figures(taus, adev)
    raw_at_1s = float(adev[np.argmin(np.abs(taus - 1.0))])
    n_true = density / math.sqrt(2.0)
    assert raw_at_1s > 1.3 * n_true  # the curve itself overstates N here
    assert f.random_walk == pytest.approx(n_true, rel=0.10)


def test_pure_white_noise_has_its_minimum_at_the_edge_and_no_walk():
    y = np.random.default_rng(8).normal(0, 0.1, 30_000)
    f = allan_figures(*allan_deviation(y, 100.0))
    assert f.bias_instability_at_edge
    assert f.rate_random_walk is None


def test_degenerate_curves_give_none_not_errors():
    empty = allan_figures([], [])
    assert empty.random_walk is None and empty.bias_instability is None
    const = allan_deviation(np.full(1000, 3.0), 100.0)
    assert np.all(const[1] == 0)
    f = allan_figures(*const)
    assert f.random_walk is None and f.bias_instability is None
    f = allan_figures([0.1, 1.0, np.nan, 10.0], [1.0, np.nan, 0.2, 0.1])
    assert f.bias_instability == pytest.approx(0.1 / FLICKER_FLOOR)


def test_slope_tolerance_changes_what_is_fitted():
    y = still_gyro(2, 100.0, 600.0, 0.025, 0.05)[:, 0]
    taus, adev = allan_deviation(y, 100.0)
    tight = allan_figures(taus, adev, AllanParams(slope_tolerance=0.05))
    loose = allan_figures(taus, adev, AllanParams(slope_tolerance=0.4))
    assert tight.random_walk_fit_s[1] < loose.random_walk_fit_s[1]


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.integers(0, 300), elements=st.floats(-1e6, 1e6)), st.floats(0.5, 1000.0))
def test_any_finite_record_gives_a_curve_or_nothing(values, rate_hz):
    taus, adev = allan_deviation(values, rate_hz)
    assert len(taus) == len(adev)
    assert np.all(np.isfinite(adev)) and np.all(adev >= 0)
    allan_figures(taus, adev)
