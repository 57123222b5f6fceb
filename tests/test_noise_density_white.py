"""Noise density where the noise is white (issue 27, item 2): the band of the Allan curve's −1/2 region,
stated, with a confidence interval, and in agreement with the same run's random walk (N = D/√2).

Oracles: the ARW (IEEE Std 952's −1/2 line of the Allan deviation, recomputed by allantools in
test_allan.py) and the χ² law for the coverage of the interval; the real record is BROAD trial 03's
initial rest (CC-BY-4.0, Laidig et al. 2021).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.io
import scipy.signal

from studio.analysis.noise import density_from_psd, noise_figures, sensor_noise
from tests.test_still_span import BROAD


def _density_from_arw(obj) -> np.ndarray:
    """The one-sided density the ARW implies, mdps/√Hz: D = √2·N, N in °/√h → °/s·√s."""
    return np.array(obj["arw_deg_rthr"]) / 60.0 * math.sqrt(2.0) * 1e3


def phone_like_gyro(seconds: float = 120.0, seed: int = 1):
    """A gyro whose spectrum falls as the issue's real phone's: ~8 mdps/√Hz below 10 Hz, ~2.4 at 60–80 Hz
    (a digital low-pass over a white floor), at the phone's 198.6 Hz."""
    fs = 198.6
    n = int(seconds * fs)
    rng = np.random.default_rng(seed)
    b, a = scipy.signal.butter(2, 22.0 / (fs / 2))
    white = rng.normal(0.0, 1.0, (n, 3)) * 8.5e-3 * math.sqrt(fs / 2)
    floor = rng.normal(0.0, 1.0, (n, 3)) * 2.4e-3 * math.sqrt(fs / 2)
    return np.arange(n) / fs, scipy.signal.lfilter(b, a, white, axis=0) * 0.93 + floor, fs


def test_a_falling_spectrum_gives_the_density_the_arw_implies():
    t, gyro, fs = phone_like_gyro()
    f, p = scipy.signal.welch(gyro[:, 0], fs=fs, nperseg=2000)
    low, high = (math.sqrt(p[(f >= a) & (f < b)].mean()) * 1e3 for a, b in ((1, 10), (60, 80)))
    assert low > 7.0 and high < 3.0  # the shape the issue measured on a real phone
    noise = sensor_noise("gyro", t, gyro)
    obj = noise.to_json()
    density, implied = np.array(obj["noise_density_mdps_rthz"]), _density_from_arw(obj)
    np.testing.assert_allclose(density, implied, rtol=0.10)
    fixed = np.array([density_from_psd(a.psd_freqs_hz, a.psd, fs) for a in noise.axes]) * 1e3
    assert (fixed < 0.7 * implied).all()  # the old 10–80 %-of-Nyquist band: the bias this replaces
    lo, hi = obj["density_band_hz"]
    assert 0 < lo < 1.0 and 5.0 < hi < 40.0  # stated, and below the roll-off
    assert all(a < d < b for a, d, b in zip(obj["noise_density_mdps_rthz_lo"], density,
                                            obj["noise_density_mdps_rthz_hi"]))


def test_density_and_arw_agree_on_a_real_resting_gyro():
    trial = scipy.io.loadmat(BROAD / "03_undisturbed_slow_rotation_C.mat")
    fs = float(np.ravel(trial["sampling_rate"])[0])
    gyro = np.degrees(trial["imu_gyr"][int(1 * fs):int(44 * fs)])
    obj = sensor_noise("gyro", np.arange(len(gyro)) / fs, gyro).to_json()
    np.testing.assert_allclose(obj["noise_density_mdps_rthz"], _density_from_arw(obj), rtol=0.10)
    assert obj["density_band_hz"][1] <= 0.8 * fs / 2 + 1e-9


def test_the_interval_covers_the_true_density_as_often_as_it_says():
    fs, n, density = 100.0, 2000, 0.01
    hits = 0
    for seed in range(120):
        y = np.random.default_rng(seed).normal(0.0, density * math.sqrt(fs / 2), n)
        a = noise_figures(None, y, "dps", rate_hz=fs)
        hits += a.noise_density_lo <= density <= a.noise_density_hi
    assert 0.55 <= hits / 120 <= 0.80  # 68.3 % nominal; binomial sd over 120 draws is 4 %
