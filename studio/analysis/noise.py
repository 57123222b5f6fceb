"""Noise figures of a still sensor, axis by axis: mean, std, PSD noise density, Allan figures, temperature drift.

Noise density is read from the one-sided Welch PSD (Hann window, linear detrend per segment) as the
root of the mean PSD over the band where the noise is white: the frequencies 1/(2τ) of the τ range
over which the Allan deviation follows its −1/2 line (the same range the random walk is fitted on), so
that the density and the ARW/VRW of one run describe the same noise (N = D/√2). A real part's spectrum
is rarely flat: a phone gyro's falls by 3× from 10 Hz to its anti-alias roll-off, and a fixed band of
10–80 % of Nyquist then reports half its white level. The band is one per sensor (the overlap of its
axes' white ranges) and is capped at `band_hi_frac` of Nyquist; without a white region it falls back to
`band_lo_frac`…`band_hi_frac` of Nyquist, with a note. Its confidence interval is the χ² law of the
averaged PSD (`density_dof`). White noise of std σ sampled at fs has a one-sided density σ/√(fs/2);
that is what the simulator injects and what datasheets quote.

Everything here is a pure function of numpy arrays (the web view calls it on a ring buffer). Units
stay the sensor's own (g, °/s, µT, Pa); `SensorNoise.to_json` scales to the `studio noise --json`
contract (µg/√Hz, mdps/√Hz, nT/√Hz, °/√h, °/h).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from studio.analysis.allan import AllanFigures, AllanParams, allan_deviation, allan_figures
from studio.analysis.allan_confidence import ConfidenceParams, allan_confidence

SENSOR_UNITS: dict[str, str] = {"accel": "g", "gyro": "dps", "mag": "ut", "pressure": "pa"}
"""The unit each sensor's values arrive in (studio Sample units)."""

AXES = ("x", "y", "z")
G_MPS2 = 9.80665


@dataclass(frozen=True, slots=True)
class NoiseParams:
    """How the noise of a still recording is measured."""

    segment_s: float = 10.0
    """Welch segment length, s (default 10; capped so that at least `MIN_WELCH_SEGMENTS` half-overlapping
    segments fit in the record). Raising gives finer frequency
    resolution (the white band starts lower) but fewer averaged segments, so a noisier PSD."""
    band_lo_frac: float = 0.1
    """Lower edge of the fallback band (no white region in the Allan curve) as a fraction of Nyquist
    (default 0.1). Lowering lets bias walk and flicker (which rise towards DC) inflate the density."""
    band_hi_frac: float = 0.8
    """Upper edge of the band as a fraction of Nyquist, the white band's cap too (default 0.8). Raising
    lets a sensor's anti-alias roll-off pull the density down."""
    white_band: bool = True
    """Read the density over the Allan curve's white-noise range (default True); False: always over
    `band_lo_frac`…`band_hi_frac` of Nyquist."""
    min_temperature_span_c: float = 0.5
    """Temperature drift is fitted only when the temperature spans at least this much, °C (default 0.5).
    Lowering fits slopes to quantisation steps of the temperature sensor."""
    allan: AllanParams = field(default_factory=AllanParams)
    confidence: ConfidenceParams = field(default_factory=ConfidenceParams)
    """Confidence level of the Allan bounds and the noise identification's minimum block count."""


@dataclass(frozen=True, slots=True)
class AxisNoise:
    """The noise figures of one axis of one sensor, in the sensor's own unit (`unit`)."""

    unit: str
    samples: int
    """Finite samples used."""
    rejected: int
    """Non-finite samples dropped (the rest is treated as one contiguous record)."""
    rate_hz: float
    mean: float
    std: float
    noise_density: float
    """unit/√Hz from the one-sided PSD over `density_band_hz` (NaN when the record is too short)."""
    noise_density_lo: float
    noise_density_hi: float
    """Confidence bounds of `noise_density` at `NoiseParams.confidence` (NaN without a band)."""
    density_band_hz: tuple[float, float] | None
    """The band the density was averaged over, Hz."""
    density_dof: float
    """Degrees of freedom of the band's mean PSD (χ²), for bounds at another confidence."""
    density_white: bool
    """True when the band is the Allan curve's white-noise range; False: the fallback band."""
    psd_freqs_hz: np.ndarray
    psd: np.ndarray
    """One-sided PSD, unit²/Hz."""
    taus_s: np.ndarray
    adev: np.ndarray
    """Overlapping Allan deviation at `taus_s`, unit."""
    adev_lo: np.ndarray
    adev_hi: np.ndarray
    """Confidence bounds of `adev` (68.3 % by default: Greenhall's EDF and the χ² law), unit; NaN where
    no noise type could be identified."""
    edf: np.ndarray
    """Greenhall's equivalent degrees of freedom of `adev` at each τ (NaN without a noise type)."""
    alpha: np.ndarray
    """Noise type at each τ, the exponent α of S(f) ∝ f^α: a float array of the integers −2…2 (0 white
    rate noise, −1 flicker, −2 rate random walk), NaN where none could be identified."""
    allan: AllanFigures
    temp_slope_per_c: float | None
    """Linear-regression slope against temperature, unit/°C (None: no temperature or too small a span)."""


def estimate_rate_hz(t_s) -> float | None:
    """1 / median positive sample period of `t_s` (s), or None when it cannot be told."""
    t = np.asarray(t_s, dtype=float)
    t = t[np.isfinite(t)]
    if len(t) < 2:
        return None
    d = np.diff(np.sort(t))
    d = d[d > 0]
    return float(1.0 / np.median(d)) if len(d) else None


MIN_WELCH_SEGMENTS = 8
"""Half-overlapping segments `psd_welch` averages at least, when the record allows (see there)."""
MIN_WELCH_SEGMENT_SAMPLES = 16
"""The shortest Welch segment, samples: a shorter Hann window leaves too few frequency bins to tell a band."""


def psd_welch(values, rate_hz: float, segment_s: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Welch PSD (unit²/Hz) of a 1-D record: Hann window, 50 % overlap, linear detrend.

    A segment is `segment_s` long, but never longer than lets `MIN_WELCH_SEGMENTS` half-overlapping
    segments fit (2/9 of the record), nor shorter than `MIN_WELCH_SEGMENT_SAMPLES`: one periodogram
    scatters by 100 % (χ² with 2 degrees of freedom) per bin, an average of K by about 1/√K, so the
    spectrum shows a level rather than noise. Averaging leaves the level of white noise (σ²/(fs/2))
    unchanged and costs only frequency resolution. Fewer than 16 samples give two empty arrays.
    """
    from scipy.signal import welch  # scipy is heavy to import; only the analysis needs it

    x = np.asarray(values, dtype=float)
    if len(x) < MIN_WELCH_SEGMENT_SAMPLES or not rate_hz > 0:
        return np.zeros(0), np.zeros(0)
    # K half-overlapping segments of n samples span (K + 1)·n/2 samples
    fitting = (2 * len(x)) // (MIN_WELCH_SEGMENTS + 1)
    nperseg = int(max(MIN_WELCH_SEGMENT_SAMPLES, min(round(segment_s * rate_hz), fitting)))
    freqs, pxx = welch(x, fs=rate_hz, window="hann", nperseg=min(nperseg, len(x)), detrend="linear",
                       scaling="density")
    return freqs, pxx


HANN_BIN_SPREAD = 1.0 + 2.0 * (4.0 / 9.0) + 2.0 * (1.0 / 36.0)
"""How many Hann-windowed PSD bins one independent one is worth: white noise's periodogram ordinates one
bin apart correlate by |−¼ / ⅜|² = 4/9, two apart by |⅛·½ / ⅜|² = 1/36 (the window's squared Fourier
coefficients), so a mean of B bins has the variance of B/1.94 independent ones."""
HANN_OVERLAP_50 = 1.0 + 2.0 * 0.167 ** 2
"""Welch's variance factor of half-overlapping Hann segments (correlation 0.167 between neighbours)."""


def welch_segments(n_samples: int, nperseg: int) -> int:
    """Segments `psd_welch` averages over a record of `n_samples` (half-overlapping, `nperseg` each)."""
    if nperseg < 1 or n_samples < nperseg:
        return 0
    return (n_samples - nperseg) // max(1, nperseg // 2) + 1


def band_dof(bins: int, segments: int) -> float:
    """χ² degrees of freedom of the mean of `bins` neighbouring Welch bins over `segments` segments."""
    if bins < 1 or segments < 1:
        return math.nan
    per_bin = 2.0 * segments / (HANN_OVERLAP_50 if segments > 1 else 1.0)
    return per_bin * max(1.0, bins / HANN_BIN_SPREAD)


def white_band_hz(fit_s: tuple[float, float] | None, rate_hz: float,
                  params: NoiseParams = NoiseParams()) -> tuple[float, float] | None:
    """The frequencies 1/(2τ) of the Allan curve's white-noise τ range `fit_s` (the random-walk fit),
    capped at `band_hi_frac` of Nyquist; None without a range. (The Allan variance at τ weighs the
    spectrum around f ≈ 0.37/τ–0.5/τ: its filter sin⁴(πfτ)/(πfτ)² peaks at πfτ = 1.17.)"""
    if fit_s is None or not rate_hz > 0:
        return None
    lo_tau, hi_tau = fit_s
    top = params.band_hi_frac * rate_hz / 2.0
    lo, hi = 1.0 / (2.0 * hi_tau), min(top, 1.0 / (2.0 * lo_tau))
    return (lo, hi) if lo < hi else None


def fallback_band_hz(rate_hz: float, params: NoiseParams = NoiseParams()) -> tuple[float, float]:
    """`band_lo_frac`…`band_hi_frac` of Nyquist, Hz."""
    return params.band_lo_frac * rate_hz / 2.0, params.band_hi_frac * rate_hz / 2.0


def band_density(freqs_hz, psd, band_hz: tuple[float, float], segments: int,
                 confidence: float) -> tuple[float, float, float, float]:
    """(density, lo, hi, dof): √(mean PSD) over `band_hz` and its χ² bounds. DC and the first bin (which
    the per-segment detrend empties) never count; a band holding no bin takes the nearest one."""
    from studio.analysis.allan_confidence import chi2_bounds

    f = np.asarray(freqs_hz, dtype=float)
    p = np.asarray(psd, dtype=float)
    if len(f) < 3:
        return math.nan, math.nan, math.nan, math.nan
    usable = np.arange(len(f)) >= 2
    inside = usable & (f >= band_hz[0]) & (f <= band_hz[1])
    if not inside.any():
        centre = math.sqrt(max(band_hz[0], f[2]) * max(band_hz[1], f[2]))
        inside = np.zeros(len(f), dtype=bool)
        inside[2 + int(np.argmin(np.abs(f[2:] - centre)))] = True
    density = float(math.sqrt(np.mean(p[inside])))
    dof = band_dof(int(inside.sum()), segments)
    lo, hi = chi2_bounds(density, dof, confidence)
    return density, float(lo), float(hi), dof


def density_from_psd(freqs_hz, psd, rate_hz: float, params: NoiseParams = NoiseParams()) -> float:
    """√(mean PSD) over the white band `band_lo_frac`…`band_hi_frac` of Nyquist (all bins but DC if it is empty)."""
    f = np.asarray(freqs_hz, dtype=float)
    p = np.asarray(psd, dtype=float)
    if len(f) < 2:
        return math.nan
    nyquist = rate_hz / 2.0
    band = (f >= params.band_lo_frac * nyquist) & (f <= params.band_hi_frac * nyquist) & (f > 0)
    if not band.any():
        band = f > 0
    return float(math.sqrt(np.mean(p[band])))


def noise_density(values, rate_hz: float, params: NoiseParams = NoiseParams()) -> float:
    """White-noise density of a 1-D record, unit/√Hz (one-sided)."""
    freqs, pxx = psd_welch(values, rate_hz, params.segment_s)
    return density_from_psd(freqs, pxx, rate_hz, params)


def temperature_slope(values, temperature_c, min_span_c: float = 0.5) -> float | None:
    """Least-squares slope of values against temperature, unit/°C (None below `min_span_c` of span)."""
    y = np.asarray(values, dtype=float)
    tc = np.asarray(temperature_c, dtype=float)
    ok = np.isfinite(y) & np.isfinite(tc)
    if ok.sum() < 3 or float(np.ptp(tc[ok])) < min_span_c:
        return None
    slope, _ = np.polyfit(tc[ok], y[ok], 1)
    return float(slope)


def noise_figures(t_s, values, unit: str, temperature_c=None, rate_hz: float | None = None,
                  params: NoiseParams = NoiseParams()) -> AxisNoise:
    """All noise figures of one axis. `rate_hz` defaults to the median sample period of `t_s`.

    Raises ValueError when the rate cannot be told (no `t_s` and no `rate_hz`) or fewer than 3 finite
    samples remain.
    """
    y = np.asarray(values, dtype=float).reshape(-1)
    if rate_hz is None:
        rate_hz = estimate_rate_hz(t_s) if t_s is not None else None
        if rate_hz is None:
            raise ValueError("cannot tell the sample rate: no usable timestamps (give the rate explicitly)")
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ValueError(f"sample rate {rate_hz} Hz is not a positive number")
    ok = np.isfinite(y)
    temps = None if temperature_c is None else np.asarray(temperature_c, dtype=float).reshape(-1)
    yk = y[ok]
    if len(yk) < 3:
        raise ValueError(f"only {len(yk)} finite samples: too few for noise figures")
    with np.errstate(over="ignore", invalid="ignore"):  # absurd values give inf/NaN figures, never a crash
        freqs, pxx = psd_welch(yk, rate_hz, params.segment_s)
        taus, adev = allan_deviation(yk, rate_hz, params=params.allan)
        conf = allan_confidence(yk, rate_hz, taus, adev, params.confidence)
        mean, std = float(np.mean(yk)), float(np.std(yk, ddof=1))
        figures = allan_figures(taus, adev, params.allan, conf.adev_lo, conf.adev_hi)
    slope = None
    if temps is not None and len(temps) == len(y):
        slope = temperature_slope(yk, temps[ok], params.min_temperature_span_c)
    return AxisNoise(
        unit=unit,
        samples=int(len(yk)),
        rejected=int(len(y) - len(yk)),
        rate_hz=float(rate_hz),
        mean=mean,
        std=std,
        **_density_fields(freqs, pxx, len(yk), rate_hz, white_band_hz(figures.random_walk_fit_s, rate_hz, params),
                          params),
        psd_freqs_hz=freqs,
        psd=pxx,
        taus_s=taus,
        adev=adev,
        adev_lo=conf.adev_lo,
        adev_hi=conf.adev_hi,
        edf=conf.edf,
        alpha=conf.alpha,
        allan=figures,
        temp_slope_per_c=slope,
    )


def _density_fields(freqs, pxx, n_samples: int, rate_hz: float, white: tuple[float, float] | None,
                    params: NoiseParams) -> dict[str, Any]:
    """AxisNoise's density fields over the white band `white` (the fallback band when None or not wanted)."""
    use_white = params.white_band and white is not None
    band = white if use_white else fallback_band_hz(rate_hz, params)
    segments = welch_segments(n_samples, 2 * (len(freqs) - 1)) if len(freqs) > 1 else 0
    density, lo, hi, dof = band_density(freqs, pxx, band, segments, params.confidence.confidence)
    return dict(noise_density=density, noise_density_lo=lo, noise_density_hi=hi,
                density_band_hz=(float(band[0]), float(band[1])) if math.isfinite(density) else None,
                density_dof=dof, density_white=bool(use_white))


def common_white_band(axes: tuple[AxisNoise, ...], params: NoiseParams = NoiseParams()) -> tuple[float, float] | None:
    """One white band for all the axes of a sensor: the overlap of their white ranges, else the median
    of their edges; None when no axis has one."""
    bands = [white_band_hz(a.allan.random_walk_fit_s, a.rate_hz, params) for a in axes]
    bands = [b for b in bands if b is not None]
    if not bands:
        return None
    lo, hi = max(b[0] for b in bands), min(b[1] for b in bands)
    if lo < hi:
        return lo, hi
    lo, hi = float(np.median([b[0] for b in bands])), float(np.median([b[1] for b in bands]))
    return (lo, hi) if lo < hi else bands[0]


def on_common_band(axes: tuple[AxisNoise, ...], params: NoiseParams = NoiseParams()) -> tuple[AxisNoise, ...]:
    """The axes with their densities re-read over the sensor's `common_white_band`."""
    band = common_white_band(axes, params)
    if len(axes) < 2 or band is None or not params.white_band:
        return axes
    return tuple(replace(a, **_density_fields(a.psd_freqs_hz, a.psd, a.samples, a.rate_hz, band, params))
                 for a in axes)


# (json key, AxisNoise → value in the sensor's unit, scale to the contract unit)
def _fields(sensor: str) -> tuple[tuple[str, Any, float], ...]:
    mean = lambda a: a.mean  # noqa: E731
    std = lambda a: a.std  # noqa: E731
    nd = lambda a: a.noise_density  # noqa: E731
    rw = lambda a: a.allan.random_walk  # noqa: E731
    bi = lambda a: a.allan.bias_instability  # noqa: E731
    rrw = lambda a: a.allan.rate_random_walk  # noqa: E731
    ts = lambda a: a.temp_slope_per_c  # noqa: E731
    if sensor == "accel":
        return (("mean_g", mean, 1.0), ("std_g", std, 1.0), ("noise_density_ug_rthz", nd, 1e6),
                ("bias_instability_ug", bi, 1e6), ("vrw_mps_rthr", rw, G_MPS2 * 60.0),
                ("temp_slope_mg_per_c", ts, 1e3))
    if sensor == "gyro":
        return (("mean_dps", mean, 1.0), ("std_dps", std, 1.0), ("noise_density_mdps_rthz", nd, 1e3),
                ("arw_deg_rthr", rw, 60.0), ("bias_instability_dph", bi, 3600.0),
                ("rrw_dph_rthr", rrw, 3600.0 * 60.0), ("temp_slope_dps_per_c", ts, 1.0))
    if sensor == "mag":
        return (("mean_ut", mean, 1.0), ("std_ut", std, 1.0), ("noise_density_nt_rthz", nd, 1e3),
                ("bias_instability_nt", bi, 1e3), ("temp_slope_ut_per_c", ts, 1.0))
    if sensor == "pressure":
        return (("mean_pa", mean, 1.0), ("std_pa", std, 1.0), ("noise_density_pa_rthz", nd, 1.0),
                ("bias_instability_pa", bi, 1.0), ("temp_slope_pa_per_c", ts, 1.0))
    raise ValueError(f"unknown sensor {sensor!r}; expected one of {', '.join(SENSOR_UNITS)}")


def sensor_fields(sensor: str) -> tuple[str, ...]:
    """The figure keys `SensorNoise.to_json` gives for a sensor (what `--datasheet` keys may name)."""
    return tuple(name for name, _, _ in _fields(sensor))


def _density_interval(a: AxisNoise) -> tuple[float, float] | None:
    return None if a.density_band_hz is None else (a.noise_density_lo, a.noise_density_hi)


# (json key of the figure, AxisNoise → its (lo, hi) in the sensor's unit); scaled like the figure
_INTERVALS = {
    "noise_density_ug_rthz": _density_interval,
    "noise_density_mdps_rthz": _density_interval,
    "noise_density_nt_rthz": _density_interval,
    "noise_density_pa_rthz": _density_interval,
    "arw_deg_rthr": lambda a: a.allan.random_walk_interval,
    "vrw_mps_rthr": lambda a: a.allan.random_walk_interval,
    "bias_instability_dph": lambda a: a.allan.bias_instability_interval,
    "bias_instability_ug": lambda a: a.allan.bias_instability_interval,
    "bias_instability_nt": lambda a: a.allan.bias_instability_interval,
    "bias_instability_pa": lambda a: a.allan.bias_instability_interval,
    "rrw_dph_rthr": lambda a: a.allan.rate_random_walk_interval,
}


def figure_interval(sensor: str, key: str, axis: AxisNoise) -> tuple[float, float] | None:
    """(lo, hi) of figure `key` of one axis, in the contract's unit (None: the figure has no interval)."""
    get = _INTERVALS.get(key)
    scale = next((sc for name, _, sc in _fields(sensor) if name == key), None)
    iv = None if get is None or scale is None else get(axis)
    if iv is None:
        return None
    lo, hi = _num(iv[0], scale), _num(iv[1], scale)
    return None if lo is None or hi is None else (lo, hi)


def interval_fields(sensor: str) -> tuple[str, ...]:
    """The Allan figures' `<figure>_lo`/`<figure>_hi` keys `SensorNoise.to_json` adds; never datasheet keys."""
    return tuple(f"{name}_{end}" for name, _, _ in _fields(sensor)
                 if name in _INTERVALS and not name.startswith("noise_density") for end in ("lo", "hi"))


def density_interval_fields(sensor: str) -> tuple[str, ...]:
    """The noise density's `_lo`/`_hi` keys (never datasheet keys either)."""
    return tuple(f"{name}_{end}" for name, _, _ in _fields(sensor) if name.startswith("noise_density")
                 for end in ("lo", "hi"))


def _json_alpha(v: float) -> int | None:
    return int(v) if math.isfinite(v) else None


def _num(v: float | None, scale: float) -> float | None:
    if v is None or not math.isfinite(v):
        return None
    return float(v) * scale


@dataclass(frozen=True, slots=True)
class SensorNoise:
    """The noise figures of every axis of one sensor (three for vectors, one for pressure)."""

    sensor: str
    axes: tuple[AxisNoise, ...]

    @property
    def rate_hz(self) -> float:
        return self.axes[0].rate_hz

    @property
    def samples(self) -> int:
        return self.axes[0].samples

    def notes(self) -> list[str]:
        """Plain-language caveats on the figures (too short a record, no white region...), axes merged."""
        names = AXES if len(self.axes) == 3 else ("",)
        at_edge = [n for n, a in zip(names, self.axes) if a.allan.bias_instability_at_edge]
        no_white = [n for n, a in zip(names, self.axes) if a.allan.random_walk is None]
        out: list[str] = []

        def label(axes: list[str]) -> str:
            return f"{self.sensor} {', '.join(axes)}".strip()

        if at_edge:
            longest = max(float(a.taus_s[-1]) for a in self.axes if len(a.taus_s))
            out.append(f"{label(at_edge)}: the Allan deviation was still falling at the longest τ ({longest:.3g} s); "
                       "bias instability is an upper bound (record longer)")
        if no_white:
            out.append(f"{label(no_white)}: no −1/2-slope (white-noise) region in the Allan curve; "
                       "no random walk figure")
        band = self.axes[0].density_band_hz
        if band is not None and not self.axes[0].density_white:
            out.append(f"{self.sensor}: the noise density is the mean over {band[0]:.3g}–{band[1]:.3g} Hz "
                       "(a fixed share of Nyquist), since no white-noise band could be told")
        for name, a in zip(names, self.axes):
            if a.rejected:
                out.append(f"{label([name])}: {a.rejected} non-finite samples dropped")
        return out

    def to_json(self, curves: bool = False) -> dict[str, Any]:
        """The sensor's `studio noise --json` object: the contract keys first, then extras.

        Vector sensors give 3-lists, pressure gives plain numbers. The Allan figures' confidence bounds
        follow as `<figure>_lo`/`<figure>_hi` (`interval_fields`). `curves` adds the Allan curve with its
        bounds and noise type per τ (`adev_lo_<unit>`, `adev_hi_<unit>`, `alpha`), and the PSD.
        """
        vector = len(self.axes) != 1
        out: dict[str, Any] = {}
        for name, get, scale in _fields(self.sensor):
            vals = [_num(get(a), scale) for a in self.axes]
            out[name] = vals if vector else vals[0]
        for name, _, scale in _fields(self.sensor):
            interval = _INTERVALS.get(name)
            if interval is None:
                continue
            for end, i in (("lo", 0), ("hi", 1)):
                vals = [None if (iv := interval(a)) is None else _num(iv[i], scale) for a in self.axes]
                out[f"{name}_{end}"] = vals if vector else vals[0]
        band = self.axes[0].density_band_hz
        out["density_band_hz"] = None if band is None else [float(band[0]), float(band[1])]
        out["rate_hz"] = self.rate_hz
        out["samples"] = self.samples
        out["notes"] = self.notes()
        if curves:
            unit = SENSOR_UNITS[self.sensor]
            out["allan"] = {"taus_s": [float(v) for v in self.axes[0].taus_s],
                            f"adev_{unit}": [[float(v) for v in a.adev] for a in self.axes],
                            f"adev_lo_{unit}": [[_num(v, 1.0) for v in a.adev_lo] for a in self.axes],
                            f"adev_hi_{unit}": [[_num(v, 1.0) for v in a.adev_hi] for a in self.axes],
                            "alpha": [[_json_alpha(v) for v in a.alpha] for a in self.axes],
                            "edf": [[_num(v, 1.0) for v in a.edf] for a in self.axes]}
            out["psd"] = {"freqs_hz": [float(v) for v in self.axes[0].psd_freqs_hz],
                          f"psd_{unit}2_per_hz": [[float(v) for v in a.psd] for a in self.axes]}
        return out


def sensor_noise(sensor: str, t_s, values, temperature_c=None, rate_hz: float | None = None,
                 params: NoiseParams = NoiseParams()) -> SensorNoise:
    """Noise figures of a sensor: `values` is N×3 (accel, gyro, mag) or N (pressure) in its studio unit."""
    unit = SENSOR_UNITS.get(sensor)
    if unit is None:
        raise ValueError(f"unknown sensor {sensor!r}; expected one of {', '.join(SENSOR_UNITS)}")
    v = np.asarray(values, dtype=float)
    cols = [v] if v.ndim == 1 else [v[:, i] for i in range(v.shape[1])]
    if rate_hz is None and t_s is not None:
        rate_hz = estimate_rate_hz(t_s)
    axes = tuple(noise_figures(t_s, c, unit, temperature_c, rate_hz, params) for c in cols)
    return SensorNoise(sensor, on_common_band(axes, params))
