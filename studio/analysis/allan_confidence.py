"""Confidence bounds and noise type for the overlapping Allan deviation at each τ.

Three steps, per NIST SP 1065 (Riley 2008) §5.3 and §5.6:

1. Noise type. The power-law exponent α of the rate's PSD (S_y(f) ∝ f^α: +2 white PM, +1 flicker PM,
   0 white FM, −1 flicker FM, −2 random-walk FM; for a gyro, white FM is angle random walk and
   random-walk FM is rate random walk) is identified at each cluster size m by the lag-1
   autocorrelation method of Riley & Greenhall (2004), for frequency-type data: average the rates in
   non-overlapping blocks of m, remove a linear trend, then with r₁ the lag-1 autocorrelation and
   δ = r₁/(1+r₁), difference the series (d = 0, 1, 2 times) until δ < 0.25; then α = −round(2δ) − 2d,
   clipped to the −2…+2 that the Allan variance can tell apart. The method needs at least
   `min_points_noise_id` blocks (30, as allantools requires); at longer τ the α of the nearest τ (in
   log τ) that has an estimate is used, which in practice is the longest estimated τ. `alpha_measured`
   says which is which.
2. Equivalent degrees of freedom, by Greenhall & Riley (2003) "Uncertainty of stability variances
   based on finite differences" (and Greenhall 2004), for the fully overlapped Allan variance: d = 2
   (second differences), F = m (unmodified), S = m (the estimator steps by one sample, τ/S). This is
   the algorithm of allantools' `edf_greenhall(alpha, d=2, m, N, overlapping=True)`, vectorised; N
   is the number of *phase* points, one more than the rate samples (θ starts at 0).
3. Bounds. σ²·edf/σ̂² is χ² with edf degrees of freedom (SP 1065 eq. 45), so for confidence c,
   lo = σ̂·√(edf/χ²_ppf(1−(1−c)/2)), hi = σ̂·√(edf/χ²_ppf((1−c)/2)).

Pure functions of numpy arrays (the web view runs them on a ring buffer); scipy is imported inside
`chi2_bounds` only, since it is heavy to import.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ONE_SIGMA = math.erf(1.0 / math.sqrt(2.0))
"""0.6827: the probability within ±1 σ of a normal variable, the usual 'error bar' confidence."""

ALPHA_MIN, ALPHA_MAX = -2, 2
"""The power-law exponents the Allan variance converges for and the lag-1 method reports (d ≤ 2)."""

_J_MAX = 100  # Greenhall & Riley's cut-off between the exact basic sum and the table approximations

# Greenhall & Riley (2003) Table 2, column d = 2 (unmodified variances, r > d + 1): 1/edf ≈ (a0 − a1/r)/r
_TABLE2_D2 = {2: (35.0 / 18.0, 1.0), 1: (790.0, 410.0), 0: (2.0 / 3.0, 1.0 / 3.0), -1: (0.852, 0.375),
              -2: (1.079, 0.368)}
_TABLE3_D2_ALPHA1 = (15.23, 12.0)  # Table 3, d = 2: the flicker-PM normaliser b0 + b1·ln m


@dataclass(frozen=True, slots=True)
class ConfidenceParams:
    """How the Allan deviation's confidence bounds are set."""

    confidence: float = ONE_SIGMA
    """Probability that the true σ(τ) lies between the bounds (default 0.683, ±1 σ). Raising (e.g. 0.95)
    widens the band; lowering narrows it. Must be in (0, 1)."""
    min_points_noise_id: int = 30
    """Fewest averaged blocks (record length / m) for a lag-1 noise identification at cluster size m
    (default 30, as allantools). Lowering identifies longer τ directly but with a noisy r₁ (a wrong α
    changes the EDF by up to ~2× there); raising carries the α of shorter τ further out."""


@dataclass(frozen=True, slots=True)
class AllanConfidence:
    """Noise type, degrees of freedom and bounds at each τ; every array shaped like the ADEV it belongs to."""

    alpha: np.ndarray
    """Power-law exponent α of S_y(f) ∝ f^α: float array holding the integers −2…2, NaN where nothing
    could be identified (no τ of the record had enough blocks, or the record is constant)."""
    alpha_measured: np.ndarray
    """bool: True where α came from this τ's own lag-1 estimate, False where it was carried from the
    nearest estimated τ."""
    edf: np.ndarray
    """Greenhall's equivalent degrees of freedom (NaN without an α)."""
    adev_lo: np.ndarray
    """Lower confidence bound of σ(τ), in the ADEV's unit (NaN without an α)."""
    adev_hi: np.ndarray
    """Upper confidence bound of σ(τ), in the ADEV's unit (NaN without an α)."""


# --- noise identification -------------------------------------------------------------------------

def _lag1(x: np.ndarray) -> np.ndarray:
    """Lag-1 autocorrelation of each column (Riley & Greenhall 2004 eq. 2), NaN for a constant column."""
    xc = x - x.mean(axis=0)
    num = np.sum(xc[:-1] * xc[1:], axis=0)
    den = np.sum(xc * xc, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def _detrend_linear(x: np.ndarray) -> np.ndarray:
    n = len(x)
    t = np.arange(n, dtype=float) - (n - 1) / 2.0
    xm = x - x.mean(axis=0)
    # einsum and the closed form Σt² = n(n²−1)/12 rather than BLAS dot products, which on a busy
    # machine (OpenBLAS threads waiting for a core) cost ~100× more for these small vectors
    return xm - t[:, None] * (np.einsum("i,ij->j", t, xm) / (n * (n * n - 1) / 12.0))


def _alpha_of_blocks(blocks: np.ndarray) -> np.ndarray:
    """α per column of block-averaged rates (at least 3 rows), NaN where r₁ is undefined."""
    x = _detrend_linear(blocks)
    alpha = np.full(x.shape[1], np.nan)
    undecided = np.ones(x.shape[1], dtype=bool)
    for d in range(3):  # d ≤ 2 differences: the Allan variance (a second difference) needs no more
        r1 = _lag1(x)
        with np.errstate(invalid="ignore", divide="ignore"):
            delta = r1 / (1.0 + r1)
        stop = undecided & (~np.isfinite(r1) | (delta < 0.25) | (d == 2))
        with np.errstate(invalid="ignore"):
            alpha[stop] = 0.0 - np.round(2.0 * delta[stop]) - 2.0 * d  # 0.0 − …: no −0 in the output
        undecided &= ~stop
        if not undecided.any() or len(x) < 3:
            break
        x = np.diff(x, axis=0)
    return np.clip(alpha, ALPHA_MIN, ALPHA_MAX)  # NaN stays NaN


def noise_alpha(values, m, min_points: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """α at each cluster size `m` of the rate record `values` (N or N×k), and which were measured.

    Returns (alpha, measured), shaped (len(m),) or (len(m), k). Cluster sizes with fewer than
    `min_points` whole blocks take the α of the nearest (in log m) measured cluster size; α is NaN
    where no cluster size at all was measured.
    """
    y = np.asarray(values, dtype=float)
    one_axis = y.ndim == 1
    y2 = y.reshape(len(y), -1)
    m = np.asarray(m, dtype=np.int64).reshape(-1)
    n, k = y2.shape
    alpha = np.full((len(m), k), np.nan)
    # Block means from one running sum: O(N/m) per cluster size instead of O(N).
    csum = np.zeros((n + 1, k))
    if n:
        np.cumsum(y2 - y2.mean(axis=0), axis=0, out=csum[1:])
    for i, mi in enumerate(m):
        blocks = n // mi if mi >= 1 else 0
        if blocks < max(min_points, 3):
            continue
        ends = csum[mi * np.arange(1, blocks + 1)]
        starts = csum[mi * np.arange(blocks)]
        alpha[i] = _alpha_of_blocks((ends - starts) / mi)
    measured = np.isfinite(alpha)
    log_m = np.log(np.maximum(m, 1).astype(float))
    for j in range(k):
        have = np.flatnonzero(measured[:, j])
        if len(have) and len(have) < len(m):
            nearest = have[np.argmin(np.abs(log_m[:, None] - log_m[have][None, :]), axis=1)]
            alpha[:, j] = alpha[nearest, j]
    if one_axis:
        return alpha[:, 0], measured[:, 0]
    return alpha, measured


# --- Greenhall's EDF -----------------------------------------------------------------------------

def _sw(t: np.ndarray, alpha: int) -> np.ndarray:
    """Greenhall & Riley eq. 7: the generalised autocovariance kernel of the phase for exponent α."""
    a = np.abs(t)
    if alpha in (2, 0, -2, -4):
        return {2: -a, 0: a ** 3, -2: a ** 5, -4: a ** 7}[alpha]
    power = {1: 2, -1: 4, -3: 6}[alpha]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(a > 0, a ** power * np.log(np.where(a > 0, a, 1.0)), 0.0)


def _sx(t: np.ndarray, f: float, alpha: int) -> np.ndarray:
    """Eq. 8: the kernel after the frequency average over F (F = ∞: the continuous limit)."""
    if math.isinf(f):
        return _sw(t, alpha + 2)
    return f * f * (2.0 * _sw(t, alpha) - _sw(t - 1.0 / f, alpha) - _sw(t + 1.0 / f, alpha))


def _sz(t: np.ndarray, f: float, alpha: int) -> np.ndarray:
    """Eq. 9 for d = 2: the kernel of the second difference, i.e. of the Allan variance terms."""
    return (6.0 * _sx(t, f, alpha) - 4.0 * _sx(t - 1.0, f, alpha) - 4.0 * _sx(t + 1.0, f, alpha)
            + _sx(t - 2.0, f, alpha) + _sx(t + 2.0, f, alpha))


def _inv_edf_sum(j_terms: float, big_m: float, s: float, f: float, alpha: int) -> float:
    """Eq. 10 divided by sz(0)²·M: 1/edf from the basic sum over lags 0…J."""
    j = np.arange(1, int(j_terms), dtype=float)
    sz0 = float(_sz(np.zeros(1), f, alpha)[0])
    szj = _sz(np.array([j_terms / s]), f, alpha)[0]
    total = sz0 * sz0 + (1.0 - j_terms / big_m) * szj * szj
    total += float(np.sum(2.0 * (1.0 - j / big_m) * _sz(j / s, f, alpha) ** 2))
    return total / (sz0 * sz0 * big_m)


def edf_oadev(alpha: int, m: int, n_phase: int) -> float:
    """Greenhall's EDF of the overlapping Allan variance at cluster size m from `n_phase` phase points.

    `alpha` must be an integer −2…2. NaN when the record holds no second difference at m (N ≤ 2m), and
    for white PM (α = 2) at r = M/m ≤ 2, a case the paper treats separately and the studio's τ grid
    (up to a tenth of the record) never reaches.
    """
    alpha, m, n_phase = int(alpha), int(m), int(n_phase)
    if not ALPHA_MIN <= alpha <= ALPHA_MAX:
        raise ValueError(f"noise exponent α = {alpha} is outside −2…2")
    big_m = float(n_phase - 2 * m)  # M = 1 + ⌊S(N − L)/m⌋ with S = F = m, L = m/F + 2m
    if m < 1 or big_m < 1:
        return math.nan
    s = float(m)
    j_terms = min(big_m, 3.0 * s)  # J = min(M, (d+1)·S)
    r = big_m / s
    if alpha <= 0:  # case 2
        if j_terms <= _J_MAX:
            f = float(m) if 3 * m <= _J_MAX else math.inf
            inv = _inv_edf_sum(j_terms, big_m, s, f, alpha)
        elif r > 3:
            a0, a1 = _TABLE2_D2[alpha]
            inv = (a0 - a1 / r) / r
        else:
            inv = _inv_edf_sum(_J_MAX, _J_MAX, _J_MAX / r, math.inf, alpha)
    elif alpha == 1:  # case 3
        if j_terms <= _J_MAX:
            inv = _inv_edf_sum(j_terms, big_m, s, float(m), 1)
        else:
            b0, b1 = _TABLE3_D2_ALPHA1
            norm = (b0 + b1 * math.log(m)) ** 2
            if r > 3:
                a0, a1 = _TABLE2_D2[1]
                inv = (a0 - a1 / r) / (norm * r)
            else:
                m_prime = _J_MAX / r
                sz0 = float(_sz(np.zeros(1), m_prime, 1)[0])
                inv = _inv_edf_sum(_J_MAX, _J_MAX, m_prime, m_prime, 1) * sz0 * sz0 / norm
    else:  # case 4, white PM
        if math.ceil(r) <= 2:
            return math.nan
        a0, a1 = _TABLE2_D2[2]
        inv = (a0 - a1 / r) / big_m
    return 1.0 / inv if inv > 0 else math.nan


def edf_oadev_array(alpha, m, n_phase: int) -> np.ndarray:
    """`edf_oadev` over arrays: `alpha` shaped (len(m),) or (len(m), k); NaN α gives NaN."""
    a = np.asarray(alpha, dtype=float)
    a2 = a.reshape(len(a), -1)
    m = np.asarray(m, dtype=np.int64).reshape(-1)
    out = np.full(a2.shape, np.nan)
    cache: dict[tuple[int, int], float] = {}  # axes usually share α, so each (α, m) is summed once
    for i, mi in enumerate(m):
        for j, aij in enumerate(a2[i]):
            if not math.isfinite(aij):
                continue
            key = (int(aij), int(mi))
            if key not in cache:
                cache[key] = edf_oadev(key[0], key[1], n_phase)
            out[i, j] = cache[key]
    return out.reshape(a.shape)


# --- bounds ----------------------------------------------------------------------------------------

def chi2_bounds(dev, edf, confidence: float = ONE_SIGMA) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of a deviation with `edf` degrees of freedom, by the χ² law (SP 1065 eq. 45).

    NaN where edf is not a positive finite number. Raises ValueError for a confidence outside (0, 1).
    """
    from scipy.stats import chi2  # heavy to import; only the analysis needs it

    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence {confidence} must be between 0 and 1 (e.g. 0.683)")
    dev = np.asarray(dev, dtype=float)
    edf = np.asarray(edf, dtype=float)
    ok = np.isfinite(edf) & (edf > 0)
    e = np.where(ok, edf, 1.0)
    tail = (1.0 - confidence) / 2.0
    lo = dev * np.sqrt(e / chi2.ppf(1.0 - tail, e))
    hi = dev * np.sqrt(e / chi2.ppf(tail, e))
    return np.where(ok, lo, np.nan), np.where(ok, hi, np.nan)


def allan_confidence(values, rate_hz: float, taus_s, adev,
                     params: ConfidenceParams = ConfidenceParams()) -> AllanConfidence:
    """Noise type, EDF and bounds for the ADEV `adev` at `taus_s` of the finite rate record `values`.

    `taus_s` and `adev` are what `allan_deviation(values, rate_hz)` returned for the same record (N or
    N×k, contiguous, non-finite samples already removed).
    """
    if not 0.0 < params.confidence < 1.0:
        raise ValueError(f"confidence {params.confidence} must be between 0 and 1 (e.g. 0.683)")
    y = np.asarray(values, dtype=float)
    sig = np.asarray(adev, dtype=float)
    m = np.round(np.asarray(taus_s, dtype=float) * rate_hz).astype(np.int64)
    alpha, measured = noise_alpha(y, m, params.min_points_noise_id)
    alpha = alpha.reshape(sig.shape)
    measured = measured.reshape(sig.shape)
    edf = edf_oadev_array(alpha, m, len(y) + 1)
    lo, hi = chi2_bounds(sig, edf, params.confidence)
    return AllanConfidence(alpha=alpha, alpha_measured=measured, edf=edf, adev_lo=lo, adev_hi=hi)
