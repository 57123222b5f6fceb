"""Overlapping Allan deviation, and the IEEE Std 952 noise figures read off its curve.

For a rate signal y sampled at fs, with θ the running integral of y, the overlapping Allan variance at
τ = m/fs is

    σ²(τ) = Σ (θ[k+2m] − 2θ[k+m] + θ[k])² / (2 τ² (N − 2m + 1))

(N samples, the sum over every k). The figures, per IEEE Std 952-1997 Annex C:

- random walk N (angle random walk for a gyro, velocity random walk for an accelerometer): the −1/2-slope
  line σ(τ) = N/√τ fitted through the white-noise part of the curve, *evaluated at τ = 1 s*. Using the
  fitted line rather than the raw point at 1 s keeps the figure right when τ = 1 s is already bent by
  bias instability or falls outside the measured range. For white noise of one-sided density D,
  N = D/√2 (σ(τ) = σ_sample/√(fs·τ) and σ_sample = D·√(fs/2)).
- bias instability B: the minimum of the curve divided by 0.664 (the flicker floor is 0.664·B).
- rate random walk K: the +1/2-slope line σ(τ) = K·√(τ/3) fitted through the random-walk part of the
  curve (after taking the fitted white-noise term out), evaluated at τ = 3 s.

Given the curve's confidence bounds (studio/analysis/allan_confidence.py), each figure also gets an
interval carried over from the points it was read from (see the `AllanFigures` fields).

The white-noise fit region is the points left of the minimum whose local log-log slope is within
`slope_tolerance` of −1/2. All functions are pure and take numpy arrays, so the web view can run them
on a ring buffer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FLICKER_FLOOR = 0.664
"""σ_min = 0.664·B for flicker (bias-instability) noise, IEEE Std 952 Table C.2."""


@dataclass(frozen=True, slots=True)
class AllanParams:
    """How the Allan deviation curve is sampled and read."""

    points_per_decade: int = 10
    """τ values per decade (default 10). Raising gives a smoother-looking curve at proportional cost."""
    max_tau_frac: float = 0.1
    """Longest τ as a fraction of the record length (default 0.1). Raising reaches longer τ, but those
    points average fewer independent clusters (at T/10 the 1-σ confidence is already about ±25 %)."""
    slope_tolerance: float = 0.15
    """How far a point's local log-log slope may stray from −1/2 to join the random-walk
    line fit (default 0.15). Raising admits points bent by the neighbouring noise term (biasing the figure
    up by up to ~10 %); lowering may leave too few points on a noisy curve (the figure is then None)."""
    white_fraction_max: float = 0.5
    """Right of the minimum, a point joins the rate-random-walk estimate only while the fitted white-noise
    term is at most this fraction of σ² (default 0.5). Raising admits points nearer the minimum, where
    the subtraction of the white term matters more; lowering keeps only the noisy long-τ tail."""


@dataclass(frozen=True, slots=True)
class AllanFigures:
    """The IEEE Std 952 figures of one axis, in the signal's own unit (e.g. °/s for a gyro)."""

    random_walk: float | None
    """N: the −1/2 line evaluated at τ = 1 s, in the signal's unit (numerically unit·√s). None when no
    white-noise region was found."""
    random_walk_fit_s: tuple[float, float] | None
    """The τ range (s) the −1/2 line was fitted over."""
    bias_instability: float | None
    """B = min σ(τ) / 0.664, unit. None for an empty curve."""
    bias_instability_tau_s: float | None
    """The τ (s) of the minimum."""
    bias_instability_at_edge: bool
    """True when the minimum is the longest τ measured: the curve was still falling, so B is only an upper
    bound (record a longer session)."""
    rate_random_walk: float | None
    """K: the +1/2 line at τ = 3 s, unit/√s (e.g. °/s/√s). None when the curve shows no random-walk rise."""
    rate_random_walk_fit_s: tuple[float, float] | None
    random_walk_interval: tuple[float, float] | None = None
    """(lo, hi) of N, unit: N scaled by the geometric mean of lo/σ and hi/σ over the points of the −1/2
    fit. The fit is a mean of log σ over those points, and the sd of a mean of errors is at most the mean
    of their sds (Cauchy–Schwarz), so this is exact for perfectly correlated points (overlapping ADEV
    points at neighbouring τ nearly are) and conservative otherwise. None without bounds or without N."""
    bias_instability_interval: tuple[float, float] | None = None
    """(lo, hi) of B, unit: the bounds of the minimum point divided by 0.664, as B itself. They do not
    include the downward pull of picking the lowest of several noisy points. None without bounds."""
    rate_random_walk_interval: tuple[float, float] | None = None
    """(lo, hi) of K, unit/√s: K scaled like N's interval, over the points of its estimate with the same
    1/τ weights, each point's log bound first multiplied by σ²/(σ² − N²/τ) (1…2: taking out the white
    term magnifies the relative error of what is left; N's own error is neglected, it comes from the
    short-τ points with hundreds of times the degrees of freedom). None without bounds or without K."""


def tau_grid(n_samples: int, rate_hz: float, params: AllanParams = AllanParams()) -> np.ndarray:
    """Log-spaced τ (s) from one sample period up to `max_tau_frac` of the record, as whole cluster sizes."""
    if n_samples < 3 or not rate_hz > 0:
        return np.zeros(0)
    m_max = max(1, min(int(n_samples * params.max_tau_frac), (n_samples - 1) // 2))
    decades = math.log10(m_max) if m_max > 1 else 0.0
    count = max(1, int(math.ceil(decades * params.points_per_decade)) + 1)
    m = np.unique(np.round(np.logspace(0.0, decades, count)).astype(np.int64))
    return m / float(rate_hz)


def allan_deviation(values, rate_hz: float, taus=None,
                    params: AllanParams = AllanParams()) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of `values` (N, or N×k for k axes) sampled at `rate_hz`.

    `taus` (s) default to `tau_grid`; each is rounded to a whole number of samples and those outside
    1 … (N−1)/2 samples are dropped, so the returned τ are the ones actually used. Returns (taus_s, adev)
    with adev shaped (len(taus),) or (len(taus), k), in the unit of `values`. Non-finite samples must be
    removed by the caller (the record is treated as contiguous).
    """
    y = np.asarray(values, dtype=float)
    one_axis = y.ndim == 1
    y2 = y.reshape(len(y), -1) if y.size else y.reshape(0, 1 if y.ndim <= 1 else y.shape[-1])
    n = len(y2)
    if taus is None:
        taus = tau_grid(n, rate_hz, params)
    m = np.unique(np.round(np.asarray(taus, dtype=float) * rate_hz).astype(np.int64)) if n else np.zeros(0, int)
    m = m[(m >= 1) & (m <= (n - 1) // 2)]
    tau0 = 1.0 / rate_hz
    # Removing the mean first keeps the running sum small: a 1 g or 101 kPa offset would otherwise eat
    # the float64 digits the second difference needs.
    theta = np.zeros((n + 1, y2.shape[1]))
    if n:
        with np.errstate(over="ignore", invalid="ignore"):
            np.cumsum((y2 - y2.mean(axis=0)) * tau0, axis=0, out=theta[1:])
    adev = np.empty((len(m), y2.shape[1]))
    with np.errstate(over="ignore", invalid="ignore"):  # absurd inputs give inf, which the readers skip
        for i, mi in enumerate(m):
            d = theta[2 * mi:] - 2.0 * theta[mi:n + 1 - mi] + theta[:n + 1 - 2 * mi]
            tau = mi * tau0
            adev[i] = np.sqrt(np.mean(d * d, axis=0) / (2.0 * tau * tau))
    taus_out = m * tau0
    return taus_out, (adev[:, 0] if one_axis else adev)


def _local_slopes(log_tau: np.ndarray, log_adev: np.ndarray) -> np.ndarray:
    if len(log_tau) < 2:
        return np.full(len(log_tau), np.nan)
    return np.gradient(log_adev, log_tau)


def _fixed_slope_fit(log_tau: np.ndarray, log_adev: np.ndarray, slope: float, at_tau_s: float) -> float:
    """Least squares in log-log with the slope held fixed: the intercept is a mean of log(σ·τ^−slope)."""
    intercept = float(np.mean(log_adev - slope * log_tau))
    return math.exp(intercept + slope * math.log(at_tau_s))


def _rate_random_walk(taus: np.ndarray, sig: np.ndarray, rw: float | None, params: AllanParams
                      ) -> tuple[float | None, tuple[float, float] | None, np.ndarray, np.ndarray]:
    """K from the rising side of the curve, with the white-noise term N²/τ taken out first.

    Right of the minimum the curve is σ² ≈ N²/τ + K²τ/3; subtracting the fitted white term removes the
    upward bias a plain +1/2 line has near the minimum, so the precise short-τ points can be used. Each
    point gives K² = 3(σ² − N²/τ)/τ; they are averaged in log with weights 1/τ, roughly the number of
    independent clusters behind each point (the long-τ points are the noisy ones).

    Also returns the points used and, per point, d log K / d log σ = σ²/(σ² − N²/τ) (for the interval).
    """
    var = sig * sig
    if rw is not None:
        rest = var - rw * rw / taus
        use = rest > (1.0 - params.white_fraction_max) * var
    else:  # no white line to take out: a plain +1/2-slope region
        rest = var
        use = np.abs(_local_slopes(np.log(taus), np.log(sig)) - 0.5) <= params.slope_tolerance
    if use.sum() < 2:  # one noisy tail point is not a slope
        return None, None, use & False, np.ones(0)
    weights = 1.0 / taus[use]
    log_k2 = np.log(3.0 * rest[use] / taus[use])
    k = math.sqrt(math.exp(float(np.sum(weights * log_k2) / np.sum(weights))))
    return k, (float(taus[use].min()), float(taus[use].max())), use, var[use] / rest[use]


def _scaled_interval(value: float | None, sig: np.ndarray, lo: np.ndarray | None, hi: np.ndarray | None,
                     use: np.ndarray, weights: np.ndarray | None = None,
                     gain: np.ndarray | None = None) -> tuple[float, float] | None:
    """`value` times the weighted geometric mean of (lo/σ)^gain and (hi/σ)^gain over the points `use`."""
    if value is None or lo is None or hi is None or not use.any():
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        log_lo = np.log(lo[use] / sig[use])
        log_hi = np.log(hi[use] / sig[use])
    if not (np.isfinite(log_lo).all() and np.isfinite(log_hi).all()):
        return None
    w = np.ones(int(use.sum())) if weights is None else weights
    g = 1.0 if gain is None else gain
    return (value * math.exp(float(np.sum(w * g * log_lo) / np.sum(w))),
            value * math.exp(float(np.sum(w * g * log_hi) / np.sum(w))))


def allan_figures(taus_s, adev, params: AllanParams = AllanParams(), adev_lo=None,
                  adev_hi=None) -> AllanFigures:
    """Random walk (−1/2 line at 1 s), bias instability (min/0.664) and rate random walk (+1/2 line at 3 s).

    With the ADEV's confidence bounds `adev_lo`/`adev_hi` (same shape as `adev`, e.g. from
    `allan_confidence`), each figure also gets its interval (see `AllanFigures`).
    """
    taus = np.asarray(taus_s, dtype=float)
    sig = np.asarray(adev, dtype=float)
    ok = np.isfinite(taus) & np.isfinite(sig) & (taus > 0) & (sig > 0)
    taus, sig = taus[ok], sig[ok]
    lo = None if adev_lo is None else np.asarray(adev_lo, dtype=float)[ok]
    hi = None if adev_hi is None else np.asarray(adev_hi, dtype=float)[ok]
    if len(taus) == 0:
        return AllanFigures(None, None, None, None, False, None, None)
    i_min = int(np.argmin(sig))
    lt, ls = np.log(taus), np.log(sig)
    slopes = _local_slopes(lt, ls)
    tol = params.slope_tolerance
    idx = np.arange(len(taus))

    white = (idx <= i_min) & (np.abs(slopes + 0.5) <= tol)
    rw = fit_rw = None
    if white.any():
        rw = _fixed_slope_fit(lt[white], ls[white], -0.5, 1.0)
        fit_rw = (float(taus[white].min()), float(taus[white].max()))

    rrw, fit_rrw, use, gain = _rate_random_walk(taus[i_min:], sig[i_min:], rw, params)
    bi = float(sig[i_min] / FLICKER_FLOOR)
    at_min = idx == i_min
    tail = (lambda a: None if a is None else a[i_min:])  # noqa: E731
    return AllanFigures(
        random_walk=rw,
        random_walk_fit_s=fit_rw,
        bias_instability=bi,
        bias_instability_tau_s=float(taus[i_min]),
        bias_instability_at_edge=bool(i_min == len(taus) - 1),
        rate_random_walk=rrw,
        rate_random_walk_fit_s=fit_rrw,
        random_walk_interval=_scaled_interval(rw, sig, lo, hi, white),
        bias_instability_interval=_scaled_interval(bi, sig, lo, hi, at_min),
        rate_random_walk_interval=_scaled_interval(rrw, sig[i_min:], tail(lo), tail(hi), use,
                                                   1.0 / taus[i_min:][use], gain),
    )
