"""Noise figures of a still board: PSD density, std, mean, Allan figures and temperature drift, against truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from studio.analysis.noise import (
    NoiseParams,
    estimate_rate_hz,
    noise_density,
    noise_figures,
    psd_welch,
    sensor_fields,
    sensor_noise,
    temperature_slope,
)
from studio.analysis.session import SessionArrays, evaluate
from studio.samples import Sample
from studio.simulator import BoardParams, SensorModelParams, SimBoard

TRUTH = SensorModelParams(accel_noise_ug_rthz=180.0, gyro_noise_mdps_rthz=40.0, mag_noise_nt_rthz=150.0,
                          gyro_bias_dps=(0.6, -1.1, 0.4), accel_offset_g=(0.012, -0.008, 0.02))


def sim_samples(rate_hz: float, seconds: float, seed: int, sensors: SensorModelParams = TRUTH) -> list[Sample]:
    """A still simulated board, timestamps from its own (jittered) microsecond clock, as a decoder gives them."""
    board = SimBoard(BoardParams(profile="still", seed=seed, rate_hz=rate_hz, sensors=sensors))
    out = []
    for r in board.readings(board.duration_samples(seconds)):
        out.append(Sample(t_s=r.t_us * 1e-6, seq=r.seq, accel_g=r.accel_g, gyro_dps=r.gyro_dps, mag_ut=r.mag_ut,
                          pressure_pa=r.pressure_pa, temperature_c=r.temperature_c))
    return out


@pytest.fixture(scope="module")
def sim_100hz() -> SessionArrays:
    return SessionArrays.from_samples(sim_samples(100.0, 300.0, seed=21))


def test_psd_convention_is_one_sided():
    fs, sigma = 200.0, 0.5
    y = np.random.default_rng(0).normal(0, sigma, 100_000)
    freqs, pxx = psd_welch(y, fs)
    assert freqs[-1] == pytest.approx(fs / 2)
    assert np.trapezoid(pxx, freqs) == pytest.approx(sigma**2, rel=0.02)  # Parseval over 0..Nyquist
    assert noise_density(y, fs) == pytest.approx(sigma / math.sqrt(fs / 2), rel=0.03)


def test_density_band_ignores_a_drift_and_a_bias_walk():
    fs, sigma = 100.0, 0.2
    density = sigma / math.sqrt(fs / 2)
    rng = np.random.default_rng(1)
    t = np.arange(60_000) / fs
    # a bias walk whose 1/f² spectrum crosses the white level at about 3 Hz, plus a linear drift
    walk = np.cumsum(rng.normal(0, 3 * density * math.pi * math.sqrt(2) / math.sqrt(fs), len(t)))
    y = rng.normal(0, sigma, len(t)) + 0.01 * t + walk
    assert noise_density(y, fs) == pytest.approx(density, rel=0.05)
    whole = noise_density(y, fs, NoiseParams(band_lo_frac=0.0))
    assert whole > 1.2 * density  # the band's lower edge is what keeps the walk out


def test_simulated_board_densities_within_ten_percent(sim_100hz):
    ev = evaluate(sim_100hz)
    out = ev.to_json()
    assert set(out) == {"accel", "gyro", "mag", "pressure", "timing"}
    truth = {"accel": ("noise_density_ug_rthz", 180.0), "gyro": ("noise_density_mdps_rthz", 40.0),
             "mag": ("noise_density_nt_rthz", 150.0)}
    for sensor, (key, value) in truth.items():
        assert out[sensor][key] == pytest.approx([value] * 3, rel=0.10), sensor
    # std follows the same model: σ = D·√(fs/2)
    assert out["gyro"]["std_dps"] == pytest.approx([40e-3 * math.sqrt(50)] * 3, rel=0.10)
    assert out["accel"]["std_g"] == pytest.approx([180e-6 * math.sqrt(50)] * 3, rel=0.10)
    # ARW per IEEE 952: σ(1 s) = D/√2, in °/√h
    assert out["gyro"]["arw_deg_rthr"] == pytest.approx([60 * 40e-3 / math.sqrt(2)] * 3, rel=0.10)
    # the means are the truth: gyro bias, accel offset plus 1 g up (flat, face up)
    assert out["gyro"]["mean_dps"] == pytest.approx([0.6, -1.1, 0.4], abs=0.01)
    assert out["accel"]["mean_g"] == pytest.approx([0.012, -0.008, 1.02], abs=5e-4)
    assert out["pressure"]["std_pa"] == pytest.approx(2.0, rel=0.1)
    assert out["accel"]["rate_hz"] == pytest.approx(100.0, rel=1e-4)


def test_density_does_not_depend_on_the_sample_rate():
    arrays = SessionArrays.from_samples(sim_samples(200.0, 90.0, seed=4))
    out = evaluate(arrays).to_json()
    assert out["gyro"]["noise_density_mdps_rthz"] == pytest.approx([40.0] * 3, rel=0.10)
    assert out["mag"]["noise_density_nt_rthz"] == pytest.approx([150.0] * 3, rel=0.10)
    assert out["gyro"]["std_dps"] == pytest.approx([40e-3 * 10.0] * 3, rel=0.10)  # √(200/2) = 10


def test_contract_fields_and_their_scaling(sim_100hz):
    gyro = sensor_noise("gyro", sim_100hz.t_s, sim_100hz.gyro_dps)
    js = gyro.to_json()
    for key in ("mean_dps", "std_dps", "noise_density_mdps_rthz", "arw_deg_rthr", "bias_instability_dph"):
        assert len(js[key]) == 3
    a = gyro.axes[1]
    assert js["noise_density_mdps_rthz"][1] == pytest.approx(a.noise_density * 1e3)
    assert js["arw_deg_rthr"][1] == pytest.approx(a.allan.random_walk * 60)
    assert js["bias_instability_dph"][1] == pytest.approx(a.allan.bias_instability * 3600)
    accel = sensor_noise("accel", sim_100hz.t_s, sim_100hz.accel_g).to_json()
    assert {"mean_g", "std_g", "noise_density_ug_rthz", "bias_instability_ug"} <= set(accel)
    mag = sensor_noise("mag", sim_100hz.t_s, sim_100hz.mag_ut).to_json()
    assert {"mean_ut", "std_ut", "noise_density_nt_rthz"} <= set(mag)
    pressure = sensor_noise("pressure", sim_100hz.t_s, sim_100hz.pressure_pa).to_json()
    assert isinstance(pressure["std_pa"], float)
    assert "curves" not in js and "allan" not in js
    curves = gyro.to_json(curves=True)
    assert len(curves["allan"]["adev_dps"]) == 3 and len(curves["allan"]["taus_s"]) == len(a.taus_s)
    assert set(sensor_fields("gyro")) <= set(js)


def test_temperature_drift_is_a_regression_slope():
    rng = np.random.default_rng(3)
    temp = np.linspace(20.0, 35.0, 20_000) + rng.normal(0, 0.05, 20_000)
    y = 0.3 + 0.004 * temp + rng.normal(0, 0.01, 20_000)
    a = noise_figures(np.arange(20_000) / 100.0, y, "dps", temperature_c=temp)
    assert a.temp_slope_per_c == pytest.approx(0.004, rel=0.03)
    assert temperature_slope(y, np.full(20_000, 25.0)) is None  # no span, no slope
    assert noise_figures(None, y, "dps", rate_hz=100.0).temp_slope_per_c is None


def test_temperature_slope_reaches_the_json_in_the_sensor_unit():
    n = 12_000
    rng = np.random.default_rng(5)
    temp = np.linspace(25.0, 30.0, n)
    samples = [Sample(t_s=i / 100.0, accel_g=(0.0, 0.0, 1.0 + 2e-4 * (temp[i] - 25) + rng.normal(0, 1e-3)),
                      temperature_c=float(temp[i])) for i in range(n)]
    out = evaluate(SessionArrays.from_samples(samples)).to_json()
    assert out["accel"]["temp_slope_mg_per_c"][2] == pytest.approx(0.2, rel=0.05)
    assert set(out) == {"accel", "timing"}


def test_non_finite_samples_are_dropped_and_counted():
    y = np.random.default_rng(6).normal(0, 1, 5000)
    y[[10, 20, 4000]] = [np.nan, np.inf, -np.inf]
    a = noise_figures(np.arange(5000) / 100.0, y, "ut")
    assert a.rejected == 3 and a.samples == 4997
    assert math.isfinite(a.noise_density) and math.isfinite(a.std)


def test_no_rate_is_a_clear_error():
    with pytest.raises(ValueError, match="sample rate"):
        noise_figures(None, np.zeros(100), "g")
    with pytest.raises(ValueError, match="sample rate"):
        noise_figures([0.0, 0.0, 0.0], np.zeros(3), "g")
    with pytest.raises(ValueError, match="too few"):
        noise_figures(np.arange(5) / 10, [1.0, np.nan, np.nan, np.nan, np.nan], "g")
    assert estimate_rate_hz([0.0, 0.01, np.nan, 0.03, 0.02]) == pytest.approx(100.0)


def test_a_sensor_at_its_own_rate_is_analysed_on_its_own_rows():
    rng = np.random.default_rng(9)
    samples = []
    for i in range(20_000):  # accel + gyro at 100 Hz, mag on every 4th sample (25 Hz)
        mag = tuple(rng.normal(0, 0.2, 3)) if i % 4 == 0 else None
        samples.append(Sample(t_s=i / 100.0, accel_g=tuple(rng.normal(0, 1e-3, 3)),
                              gyro_dps=tuple(rng.normal(0, 0.1, 3)), mag_ut=mag))
    ev = evaluate(SessionArrays.from_samples(samples))
    out = ev.to_json()
    assert out["mag"]["rate_hz"] == pytest.approx(25.0, rel=1e-6)
    assert out["gyro"]["rate_hz"] == pytest.approx(100.0, rel=1e-6)
    assert out["mag"]["noise_density_nt_rthz"] == pytest.approx([200.0 / math.sqrt(12.5)] * 3, rel=0.1)
    assert out["timing"]["gaps"] == 0  # the stream itself is complete


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.integers(0, 200), elements=st.floats(allow_nan=True, allow_infinity=True)))
def test_garbage_values_never_crash(values):
    try:
        a = noise_figures(np.arange(len(values)) / 50.0, values, "g")
    except ValueError as exc:
        assert "samples" in str(exc) or "rate" in str(exc)
        return
    assert a.samples + a.rejected == len(values)
