"""Allan deviation confidence bounds and noise identification, against NIST SP 1065, allantools and Monte Carlo."""

from __future__ import annotations

import contextlib
import io
import math

import numpy as np
import pytest

from studio.analysis.allan import FLICKER_FLOOR, allan_deviation, allan_figures
from studio.analysis.allan_confidence import (
    ONE_SIGMA,
    ConfidenceParams,
    allan_confidence,
    chi2_bounds,
    edf_oadev,
    noise_alpha,
)
from studio.analysis.datasheets import parse_datasheet_items
from studio.analysis.noise import interval_fields, sensor_fields, sensor_noise

at = pytest.importorskip("allantools")


def nbs14_1000() -> np.ndarray:
    """NIST SP 1065 §12 (p. 107) test set: the Lewis–Goodman–Miller generator n ← 16807·n mod (2³¹ − 1)
    from 1234567890, scaled to 0…1, 1000 frequency points."""
    n = [1234567890]
    for _ in range(999):
        n.append((16807 * n[-1]) % 2147483647)
    assert n[1:4] == [395529916, 1209410747, 633705974]  # the first values SP 1065 prints
    return np.array(n, dtype=float) / 2147483647.0


def flicker_fm(n: int, rng: np.random.Generator) -> np.ndarray:
    """1/f rate noise by spectral shaping: complex Gaussian bins scaled by f^−1/2, inverse real FFT."""
    f = np.fft.rfftfreq(n)
    spec = rng.normal(size=len(f)) + 1j * rng.normal(size=len(f))
    spec[0] = 0.0
    spec[1:] /= np.sqrt(f[1:])
    return np.fft.irfft(spec, n)


def quiet(fn, *args, **kwargs):
    """allantools prints on some paths; keep the test log clean."""
    with contextlib.redirect_stdout(io.StringIO()):
        return fn(*args, **kwargs)


# --- the published NBS14 values -----------------------------------------------------------------

def test_oadev_matches_sp1065_nbs14_1000_point_table():
    # NIST SP 1065 Table 31 (p. 108), overlapping Allan deviation of the 1000-point set at τ = 1, 10, 100
    taus, adev = allan_deviation(nbs14_1000(), 1.0, taus=[1.0, 10.0, 100.0])
    assert list(taus) == [1.0, 10.0, 100.0]
    np.testing.assert_allclose(adev, [2.922319e-01, 9.159953e-02, 3.241343e-02], rtol=2e-6)


def test_oadev_matches_sp1065_nbs14_9_point_frequency_set():
    # NIST SP 1065 Table 30 (p. 107): OADEV of the 9 frequency values at τ = 1 and 2
    y = [892.0, 809.0, 823.0, 798.0, 671.0, 644.0, 883.0, 903.0, 677.0]
    _, adev = allan_deviation(y, 1.0, taus=[1.0, 2.0])
    np.testing.assert_allclose(adev, [91.22945, 85.95287], rtol=1e-6)


def test_nbs14_is_white_fm_and_its_bounds_match_allantools():
    y = nbs14_1000()  # uniform deviates, independent: white FM
    taus, adev = allan_deviation(y, 1.0, taus=[1.0, 10.0, 30.0])
    conf = allan_confidence(y, 1.0, taus, adev)
    assert list(conf.alpha) == [0.0, 0.0, 0.0] and conf.alpha_measured.all()
    for m, dev, lo, hi in zip([1, 10, 30], adev, conf.adev_lo, conf.adev_hi):
        ref = quiet(at.confidence_interval_noiseID, at.frequency2phase(y, 1.0), dev, m, dev_type="oadev",
                    data_type="phase")
        assert (lo, hi) == pytest.approx(ref, rel=1e-9)


# --- Greenhall's EDF ----------------------------------------------------------------------------

@pytest.mark.parametrize("n_phase", [31, 257, 1001, 60_001])
def test_edf_matches_allantools_edf_greenhall(n_phase):
    for m in [1, 2, 3, 7, 20, 33, 34, 60, 150, 1000, 6000]:
        if n_phase - 2 * m < 1:
            assert math.isnan(edf_oadev(0, m, n_phase))
            continue
        for alpha in (2, 1, 0, -1, -2):
            try:
                ref = quiet(at.edf_greenhall, alpha=alpha, d=2, m=m, N=n_phase, overlapping=True, modified=False)
            except NotImplementedError:  # white PM at r ≤ 2: we say NaN
                assert math.isnan(edf_oadev(alpha, m, n_phase))
                continue
            assert edf_oadev(alpha, m, n_phase) == pytest.approx(ref, rel=1e-9), (alpha, m)


def test_edf_agrees_with_a_monte_carlo_of_white_fm():
    # The EDF is 2·E[σ̂²]²/Var[σ̂²]; 2000 independent white-FM records measure it directly. Greenhall's
    # model (as allantools, and this module, compute it) is off by up to ~20 % at the smallest m: at m = 1
    # it gives ~0.78·N where the Monte Carlo (and SP 1065 Table 5's white-FM formula) give ~2N/3, at
    # m = 4 ~15 % low. There the EDF is in the hundreds, so the bounds move by a few tenths of a percent.
    rng = np.random.default_rng(7)
    n = 1000
    y = rng.normal(size=(n, 2000))
    for m, tol in ((1, 0.22), (4, 0.2), (20, 0.1), (100, 0.1)):
        _, adev = allan_deviation(y, 1.0, taus=[m])
        var = adev[0] ** 2
        mc = 2.0 * var.mean() ** 2 / var.var()
        assert edf_oadev(0, m, n + 1) == pytest.approx(mc, rel=tol), m


def test_edf_rejects_an_exponent_outside_the_allan_range():
    with pytest.raises(ValueError, match="outside"):
        edf_oadev(-3, 4, 1000)


# --- χ² bounds ----------------------------------------------------------------------------------

def test_bounds_match_allantools_confidence_interval():
    for dev, edf in ((0.3, 2.5), (1.0, 10.0), (2e-3, 700.0)):
        for ci in (ONE_SIGMA, 0.95):
            lo, hi = chi2_bounds(dev, edf, ci)
            assert (float(lo), float(hi)) == pytest.approx(at.confidence_interval(dev, edf, ci), rel=1e-12)


def test_bounds_by_hand_for_one_degree_of_freedom():
    # χ²₁ quantiles are squared normal quantiles: ppf(p) = Φ⁻¹((1+p)/2)²; 0.84135 → z = 1.40776…
    from statistics import NormalDist

    tail = (1 - ONE_SIGMA) / 2
    q_hi = NormalDist().inv_cdf((1 + (1 - tail)) / 2) ** 2
    q_lo = NormalDist().inv_cdf((1 + tail) / 2) ** 2
    lo, hi = chi2_bounds(1.0, 1.0)
    assert float(lo) == pytest.approx(1 / math.sqrt(q_hi), rel=1e-9)
    assert float(hi) == pytest.approx(1 / math.sqrt(q_lo), rel=1e-9)


def test_bad_confidence_is_a_clear_error_and_a_wider_level_widens():
    with pytest.raises(ValueError, match="confidence"):
        chi2_bounds(1.0, 5.0, 1.5)
    y = np.random.default_rng(1).normal(size=3000)
    taus, adev = allan_deviation(y, 10.0)
    with pytest.raises(ValueError, match="confidence"):
        allan_confidence(y, 10.0, taus, adev, ConfidenceParams(confidence=0.0))
    narrow = allan_confidence(y, 10.0, taus, adev)
    wide = allan_confidence(y, 10.0, taus, adev, ConfidenceParams(confidence=0.95))
    assert np.all(wide.adev_lo < narrow.adev_lo) and np.all(wide.adev_hi > narrow.adev_hi)


# --- noise identification -----------------------------------------------------------------------

def test_noise_id_matches_allantools_autocorr_noise_id():
    rng = np.random.default_rng(3)
    n = 3000
    records = [rng.normal(size=n), np.cumsum(rng.normal(size=n)), np.diff(rng.normal(size=n + 1)),
               flicker_fm(n, rng), np.diff(flicker_fm(n + 1, rng)), rng.normal(size=n) + 0.01 * np.arange(n)]
    ms = [1, 2, 5, 10, 25, 100]
    for y in records:
        ours, measured = noise_alpha(y, ms)
        assert measured.all()
        ref = [quiet(at.autocorr_noise_id, y, m, data_type="freq", dmin=0, dmax=2)[0] for m in ms]
        np.testing.assert_array_equal(ours, np.clip(ref, -2, 2))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noise_id_of_power_law_noise_of_known_type(seed):
    rng = np.random.default_rng(seed)
    n = 8192
    known = {0: rng.normal(size=n),                      # white FM (angle random walk)
             -1: flicker_fm(n, rng),                     # flicker FM (bias instability)
             -2: np.cumsum(rng.normal(size=n)),          # random-walk FM (rate random walk)
             2: np.diff(rng.normal(size=n + 1))}         # white PM (a white angle, differentiated)
    for alpha, y in known.items():
        ours, _ = noise_alpha(y, [1, 2])
        assert list(ours) == [alpha, alpha], alpha
    # the axes of an N×k record are identified independently
    both, _ = noise_alpha(np.column_stack([known[0], known[-2]]), [1, 4, 16])
    np.testing.assert_array_equal(both, [[0, -2]] * 3)


def test_long_tau_takes_the_nearest_identified_alpha():
    rng = np.random.default_rng(4)
    y = np.cumsum(rng.normal(size=3000))  # random-walk FM, so α = −2 wherever it is measured
    ms = [1, 10, 100, 101, 300, 1000]
    alpha, measured = noise_alpha(y, ms)  # 3000 // m ≥ 30 only up to m = 100
    assert list(measured) == [True, True, True, False, False, False]
    assert list(alpha) == [-2] * 6
    lowered, measured = noise_alpha(y, ms, min_points=3)
    assert measured.all() and list(lowered[:3]) == [-2] * 3
    # a record too short for any estimate has no α and so no bounds
    short = rng.normal(size=25)
    taus, adev = allan_deviation(short, 1.0)
    conf = allan_confidence(short, 1.0, taus, adev)
    assert np.isnan(conf.alpha).all() and np.isnan(conf.adev_lo).all() and np.isnan(conf.adev_hi).all()
    # a constant record: no autocorrelation to measure
    flat, measured = noise_alpha(np.full(500, 2.0), [1, 5])
    assert np.isnan(flat).all() and not measured.any()


# --- the naive oracle: coverage -----------------------------------------------------------------

def test_68_percent_bounds_cover_the_true_white_noise_adev_in_68_percent_of_records():
    # White rate noise of std σ at fs: σ_A(τ) = σ/√(fs·τ) exactly (the cluster means are independent).
    fs, sigma, records = 50.0, 0.2, 600  # ±0.02 binomial sd on each coverage
    y = np.random.default_rng(2024).normal(0.0, sigma, (2000, records))
    taus, adev = allan_deviation(y, fs, taus=[1 / fs, 10 / fs, 50 / fs, 200 / fs])
    conf = allan_confidence(y, fs, taus, adev)
    truth = sigma / np.sqrt(fs * taus)[:, None]
    covered = (conf.adev_lo <= truth) & (truth <= conf.adev_hi)
    for i, m in enumerate([1, 10, 50, 200]):
        assert 0.60 <= covered[i].mean() <= 0.76, (m, covered[i].mean())
    assert np.all(conf.adev_lo <= adev) and np.all(adev <= conf.adev_hi)


def test_random_walk_interval_covers_the_truth_and_is_tight():
    # 100 white-noise records: the −1/2 line's interval is conservative (correlated points), so it
    # must cover N = σ/√fs at least as often as a 68 % interval, while staying a few percent wide.
    fs, sigma = 100.0, 0.05
    y = np.random.default_rng(9).normal(0.0, sigma, (20_000, 100))
    taus, adev = allan_deviation(y, fs)
    conf = allan_confidence(y, fs, taus, adev)
    truth = sigma / math.sqrt(fs)
    hits = widths = 0
    for j in range(y.shape[1]):
        f = allan_figures(taus, adev[:, j], adev_lo=conf.adev_lo[:, j], adev_hi=conf.adev_hi[:, j])
        lo, hi = f.random_walk_interval
        assert lo < f.random_walk < hi
        hits += lo <= truth <= hi
        widths += (hi - lo) / f.random_walk
    assert hits / y.shape[1] >= 0.68
    assert widths / y.shape[1] < 0.1


def test_figure_intervals_come_from_the_points_they_were_read_from():
    rng = np.random.default_rng(11)
    fs, n = 100.0, 180_000  # white noise plus a strong bias walk: all three figures exist
    y = rng.normal(0, 0.025 * math.sqrt(fs / 2), n) + np.cumsum(rng.normal(0, 0.02 / math.sqrt(fs), n))
    taus, adev = allan_deviation(y, fs)
    conf = allan_confidence(y, fs, taus, adev)
    f = allan_figures(taus, adev, adev_lo=conf.adev_lo, adev_hi=conf.adev_hi)
    i_min = int(np.argmin(adev))
    assert f.bias_instability_interval == pytest.approx(
        (conf.adev_lo[i_min] / FLICKER_FLOOR, conf.adev_hi[i_min] / FLICKER_FLOOR))
    for value, (lo, hi) in ((f.random_walk, f.random_walk_interval), (f.bias_instability, f.bias_instability_interval),
                            (f.rate_random_walk, f.rate_random_walk_interval)):
        assert lo < value < hi
    # K is read from long τ (few degrees of freedom), N from short τ: K's interval is much wider
    rel = lambda iv, v: (iv[1] - iv[0]) / v  # noqa: E731
    assert rel(f.rate_random_walk_interval, f.rate_random_walk) > 5 * rel(f.random_walk_interval, f.random_walk)
    assert rel(f.rate_random_walk_interval, f.rate_random_walk) < 1.0
    assert allan_figures(taus, adev).random_walk_interval is None  # no bounds given, no intervals


# --- the JSON contract --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def gyro_noise():
    rng = np.random.default_rng(5)
    fs, n = 100.0, 30_000
    y = rng.normal(0, 0.2, (n, 3)) + np.cumsum(rng.normal(0, 0.003, (n, 3)), axis=0)
    return sensor_noise("gyro", np.arange(n) / fs, y)


def test_curves_json_has_bounds_and_alpha_beside_the_adev(gyro_noise):
    js = gyro_noise.to_json(curves=True)
    allan = js["allan"]
    assert {"taus_s", "adev_dps", "adev_lo_dps", "adev_hi_dps", "alpha"} <= set(allan)
    n = len(allan["taus_s"])
    for key in ("adev_dps", "adev_lo_dps", "adev_hi_dps", "alpha"):
        assert len(allan[key]) == 3 and all(len(row) == n for row in allan[key]), key
    adev, lo, hi = (np.array(allan[k], dtype=float) for k in ("adev_dps", "adev_lo_dps", "adev_hi_dps"))
    assert np.all(lo < adev) and np.all(adev < hi)
    assert all(type(a) is int and a in (-2, -1, 0, 1, 2) for row in allan["alpha"] for a in row)
    assert allan["alpha"][0][0] == 0  # white noise dominates the shortest τ


def test_figure_intervals_are_in_every_sensor_object_scaled_like_the_figure(gyro_noise):
    js = gyro_noise.to_json()
    assert "allan" not in js
    assert set(interval_fields("gyro")) == {f"{k}_{e}" for k in ("arw_deg_rthr", "bias_instability_dph",
                                                                 "rrw_dph_rthr") for e in ("lo", "hi")}
    assert set(interval_fields("gyro")) <= set(js)
    a = gyro_noise.axes[0].allan
    assert js["arw_deg_rthr_lo"][0] == pytest.approx(a.random_walk_interval[0] * 60.0)
    assert js["bias_instability_dph_hi"][0] == pytest.approx(a.bias_instability_interval[1] * 3600.0)
    for key in ("arw_deg_rthr", "bias_instability_dph"):
        for lo, v, hi in zip(js[f"{key}_lo"], js[key], js[f"{key}_hi"]):
            assert lo < v < hi
    assert set(interval_fields("accel")) == {"bias_instability_ug_lo", "bias_instability_ug_hi",
                                             "vrw_mps_rthr_lo", "vrw_mps_rthr_hi"}
    assert set(interval_fields("mag")) == {"bias_instability_nt_lo", "bias_instability_nt_hi"}
    rng = np.random.default_rng(6)
    pressure = sensor_noise("pressure", np.arange(5000) / 25.0, 101325.0 + rng.normal(0, 2.0, 5000)).to_json()
    assert isinstance(pressure["bias_instability_pa_lo"], float)
    assert pressure["bias_instability_pa_lo"] < pressure["bias_instability_pa"] < pressure["bias_instability_pa_hi"]


def test_interval_keys_are_not_datasheet_keys():
    assert sensor_fields("gyro") == ("mean_dps", "std_dps", "noise_density_mdps_rthz", "arw_deg_rthr",
                                     "bias_instability_dph", "rrw_dph_rthr", "temp_slope_dps_per_c")
    assert sensor_fields("accel") == ("mean_g", "std_g", "noise_density_ug_rthz", "bias_instability_ug",
                                      "vrw_mps_rthr", "temp_slope_mg_per_c")
    for sensor in ("accel", "gyro", "mag", "pressure"):
        assert not set(interval_fields(sensor)) & set(sensor_fields(sensor))
    figures, errors = parse_datasheet_items(["gyro.arw_deg_rthr_hi=1", "gyro.arw_deg_rthr=1"])
    assert len(errors) == 1 and "has no figure" in errors[0] and len(figures) == 1


def test_allan_panel_draws_a_band_per_axis(gyro_noise):
    pytest.importorskip("matplotlib")
    from types import SimpleNamespace

    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    from studio.analysis.plots import _draw_allan

    ax = Figure().add_subplot()
    _draw_allan(ax, SimpleNamespace(sensors={"gyro": gyro_noise}), "gyro")
    bands = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 3
    lo_y = bands[0].get_paths()[0].vertices[:, 1]
    assert lo_y.min() == pytest.approx(np.nanmin(gyro_noise.axes[0].adev_lo), rel=1e-6)
