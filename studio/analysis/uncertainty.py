"""The intervals datasheet verdicts are judged on: each figure's bounds at the verdict's confidence, per axis.

The figures' own `_lo`/`_hi` (68 %) are for reading; a verdict needs its own level, shared out over the
axes (`axis_confidence`). From the same ingredients as those bounds, at another level:

- noise density: the χ² law of the band's mean PSD (`AxisNoise.density_dof`);
- random walk, bias instability, rate random walk: the Allan points' χ² bounds from Greenhall's EDF,
  carried into the figures as `allan_figures` does;
- mean: ± z·s, with s the standard error of the mean over the span T read off the Allan curve: the
  deviation at its longest τ, scaled by √(τ/T) while the curve is still falling (white noise: exactly
  σ/√N), unscaled when it has turned up (flicker and random walk average out no faster than that).
"""

from __future__ import annotations

import math

import numpy as np

from studio.analysis.allan import AllanParams, allan_figures
from studio.analysis.allan_confidence import chi2_bounds
from studio.analysis.noise import AxisNoise, SensorNoise, figure_interval, sensor_fields


def axis_confidence(confidence: float, axes: int) -> float:
    """Per-axis level so that all `axes` intervals hold together at least `confidence` (Bonferroni)."""
    return 1.0 - (1.0 - confidence) / max(1, axes)


def _at(axis: AxisNoise, confidence: float, allan: AllanParams) -> AxisNoise:
    """The axis with its density and Allan-figure bounds at `confidence` instead of the reading level."""
    from dataclasses import replace

    d_lo, d_hi = chi2_bounds(axis.noise_density, axis.density_dof, confidence)
    lo, hi = chi2_bounds(axis.adev, axis.edf, confidence)
    return replace(axis, noise_density_lo=float(d_lo), noise_density_hi=float(d_hi),
                   allan=allan_figures(axis.taus_s, axis.adev, allan, lo, hi))


def mean_interval(axis: AxisNoise, confidence: float) -> tuple[float, float] | None:
    """(lo, hi) of the axis's mean, in its own unit (None without an Allan curve)."""
    from scipy.stats import norm

    ok = np.isfinite(axis.adev) & (axis.adev > 0)
    if not ok.any() or not axis.rate_hz > 0:
        return None
    tau, sig = float(axis.taus_s[ok][-1]), float(axis.adev[ok][-1])
    record_s = axis.samples / axis.rate_hz
    se = sig * math.sqrt(tau / record_s) if axis.allan.bias_instability_at_edge else sig
    z = float(norm.ppf(0.5 + confidence / 2.0))
    return axis.mean - z * se, axis.mean + z * se


def verdict_intervals(noise: SensorNoise, confidence: float,
                      allan: AllanParams = AllanParams()) -> dict[str, tuple[tuple[float, float] | None, ...]]:
    """SENSOR.FIELD → per axis (lo, hi) of the signed figure in the contract's unit, at `confidence` for
    all the axes together; figures with no interval are left out."""
    level = axis_confidence(confidence, len(noise.axes))
    axes = [_at(a, level, allan) for a in noise.axes]
    out: dict[str, tuple[tuple[float, float] | None, ...]] = {}
    for key in sensor_fields(noise.sensor):
        if key.startswith("mean_"):
            out[f"{noise.sensor}.{key}"] = tuple(mean_interval(a, level) for a in noise.axes)
            continue
        ivs = tuple(figure_interval(noise.sensor, key, a) for a in axes)
        if any(iv is not None for iv in ivs):
            out[f"{noise.sensor}.{key}"] = ivs
    return out
