"""NXP's orientation low-pass (Q3, Q3M, Q6MA) and the scalar exponential low-pass (altitude)."""

from __future__ import annotations

import math

from studio.fusion.estimator import finite_or_none
from studio.rotations import Quat, quat_conj, quat_from_nxp_matrix, quat_mul, quat_normalise, rotvec_from_quat


def lpf_coefficient(dt_s: float, tau_s: float) -> float:
    """NXP's flpf = dt/tau, clamped to 1 when tau <= dt (no filtering)."""
    if tau_s <= dt_s or tau_s <= 0.0:
        return 1.0
    return max(0.0, dt_s / tau_s)


class OrientationLowPass:
    """V7 fLPFOrientationQuaternion: small rotations are smoothed, large ones pass faster.

    Δq = conj(q_lp) ⊗ q_new (w >= 0); its vector part is scaled by flpf + (1 − flpf)·|vector|, w is
    recomputed, and q_lp ← q_lp ⊗ Δq. `omega_dps` is NXP's virtual gyro: rotation vector(Δq)/dt.
    """

    def __init__(self, tau_s: float) -> None:
        self.tau_s = tau_s
        self.reset()

    def reset(self) -> None:
        self.q: Quat | None = None
        self.omega_dps: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def update(self, q_new: Quat, dt_s: float) -> Quat:
        if self.q is None:
            self.q = q_new
            return q_new
        f = lpf_coefficient(dt_s, self.tau_s)
        dq = quat_normalise(quat_mul(quat_conj(self.q), q_new))
        vec = math.sqrt(dq[1] * dq[1] + dq[2] * dq[2] + dq[3] * dq[3])
        k = f + (1.0 - f) * vec
        x, y, z = dq[1] * k, dq[2] * k, dq[3] * k
        s = x * x + y * y + z * z
        dq = (math.sqrt(1.0 - s) if s <= 1.0 else 0.0, x, y, z)
        if dt_s > 0.0:
            rv = rotvec_from_quat(dq)
            c = math.degrees(1.0) / dt_s
            self.omega_dps = (rv[0] * c, rv[1] * c, rv[2] * c)
        self.q = quat_normalise(quat_mul(self.q, dq))
        return self.q


class ScalarLowPass:
    """Exponential low-pass y ← y + flpf·(x − y), started at the first value."""

    def __init__(self, tau_s: float) -> None:
        self.tau_s = tau_s
        self.value: float | None = None

    def reset(self) -> None:
        self.value = None

    def update(self, x: float, dt_s: float) -> float:
        if self.value is None:
            self.value = x
        else:
            self.value += lpf_coefficient(dt_s, self.tau_s) * (x - self.value)
        return self.value


class LowPassedEstimator:
    """Mixin for the one-sensor basic algorithms (tilt, compass2d): a matrix from one reading, then the NXP low-pass.

    Subclasses set `sensor` (the Sample attribute read) and implement `matrix(v_device)`; `filtered(sample)`
    returns (t_s, low-passed quaternion) or None, counting dropped readings like every estimator.
    """

    sensor = "accel_g"

    def _setup_lowpass(self, tau_s: float) -> None:
        self.lpf = OrientationLowPass(tau_s)

    def reset(self) -> None:
        super().reset()  # type: ignore[misc]
        self.lpf.reset()

    def device_vector(self, v):
        raise NotImplementedError

    def matrix(self, v_device):
        raise NotImplementedError

    def filtered(self, sample):
        v, bad = finite_or_none(getattr(sample, self.sensor))
        key = self.sensor.split("_")[0]
        if bad:
            self.dropped[key] += 1
        if v is None:
            return None
        step = self.clock.step(sample.t_s)
        if step is None:
            self.dropped["time"] += 1
            return None
        t, dt = step
        return t, self.lpf.update(quat_from_nxp_matrix(self.matrix(self.device_vector(v))), dt)


def butterworth2_coeffs(period_s: float, cutoff_x_period: float) -> tuple[float, float, float, float, float]:
    """A second-order Butterworth low-pass by the bilinear transform: (period_s, b0, b1, a1, a2), b2 = b0.

    `cutoff_x_period` is the cut-off frequency (Hz) times the period (s), below 0.5 (Nyquist).
    """
    C = math.tan(math.pi * cutoff_x_period)
    D = C * C + math.sqrt(2.0) * C + 1.0
    b0 = C * C / D
    return (period_s, b0, 2.0 * b0, 2.0 * (C * C - 1.0) / D, (1.0 - math.sqrt(2.0) * C + C * C) / D)


def butterworth2_steady(x, c) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """The states (z1, z2) of `butterworth2_step` in the steady state of a constant 3-vector input x."""
    _, b0, _, _, a2 = c
    return ((x[0] * (1.0 - b0), x[1] * (1.0 - b0), x[2] * (1.0 - b0)),
            (x[0] * (b0 - a2), x[1] * (b0 - a2), x[2] * (b0 - a2)))


def butterworth2_step(c, x, z1, z2):
    """One step of the filter `c` (`butterworth2_coeffs`) on a 3-vector, direct form II transposed:
    returns (y, z1, z2), written out per axis because generator expressions cost more than the arithmetic."""
    _, b0, b1, a1, a2 = c
    y = (b0 * x[0] + z1[0], b0 * x[1] + z1[1], b0 * x[2] + z1[2])
    return (y, (b1 * x[0] - a1 * y[0] + z2[0], b1 * x[1] - a1 * y[1] + z2[1], b1 * x[2] - a1 * y[2] + z2[2]),
            (b0 * x[0] - a2 * y[0], b0 * x[1] - a2 * y[1], b0 * x[2] - a2 * y[2]))
