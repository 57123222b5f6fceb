"""Ground-truth motions for the simulated board: seeded, deterministic, and sampled at any time step.

A motion is stepped forward in time and reports the board-to-ENU orientation, the body-frame
angular rate and the linear acceleration. `Tumble` covers all orientations (what a magnetic
calibration needs) with pauses (what an accelerometer calibration and gyro-offset estimate need).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.rotations import IDENTITY, quat_from_rotvec, quat_mul, quat_normalise
from studio.samples import Quat, Vec3


@dataclass(frozen=True, slots=True)
class MotionState:
    """The truth at one instant."""

    t_s: float
    quat_wxyz: Quat
    """Board-to-ENU rotation."""
    gyro_dps: Vec3
    """Angular rate about the board axes."""
    lin_accel_enu_g: Vec3
    """Linear acceleration of the board in the ENU frame, in g (excluding gravity)."""


@dataclass(frozen=True, slots=True)
class TumbleParams:
    """Slow tumbling with pauses. Raising the rates tumbles faster (coverage fills sooner, pose blurs)."""

    peak_rate_dps: float = 60.0
    """Peak angular rate about each axis, °/s (default 60)."""
    move_s: float = 8.0
    """Length of each moving stretch, s (default 8)."""
    pause_s: float = 2.5
    """Length of each still pause between moving stretches, s (default 2.5; 0 disables pauses)."""
    lin_accel_g: float = 0.02
    """Amplitude of the linear acceleration while moving, g (default 0.02, a hand holding the board)."""


class Still:
    """The board at rest in a fixed orientation (default: flat, face up, board y pointing north)."""

    def __init__(self, quat_wxyz: Quat = IDENTITY) -> None:
        self._q = quat_normalise(quat_wxyz)
        self._t_s = 0.0

    def step(self, dt_s: float) -> MotionState:
        self._t_s += dt_s
        return MotionState(self._t_s, self._q, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


class Spin:
    """A constant rotation about one board axis (e.g. yaw on a turntable)."""

    def __init__(self, axis: Vec3 = (0.0, 0.0, 1.0), rate_dps: float = 30.0, start: Quat = IDENTITY) -> None:
        n = math.sqrt(sum(c * c for c in axis))
        self._omega = tuple(c / n * rate_dps for c in axis)
        self._q = quat_normalise(start)
        self._t_s = 0.0

    def step(self, dt_s: float) -> MotionState:
        self._t_s += dt_s
        w = self._omega
        self._q = quat_normalise(
            quat_mul(self._q, quat_from_rotvec(*(math.radians(c) * dt_s for c in w)))
        )
        return MotionState(self._t_s, self._q, w, (0.0, 0.0, 0.0))  # type: ignore[arg-type]


class Tumble:
    """Smooth random tumbling about all three axes, with still pauses; deterministic for a seed."""

    def __init__(self, seed: int = 0, params: TumbleParams = TumbleParams()) -> None:
        rng = np.random.default_rng(seed)
        self.params = params
        # Incommensurate frequencies per axis make the orientation wander over the whole sphere.
        self._freq_hz = rng.uniform(0.03, 0.12, size=(3, 3))
        self._phase = rng.uniform(0, 2 * math.pi, size=(3, 3))
        self._amp = rng.uniform(0.5, 1.0, size=(3, 3))
        self._amp /= self._amp.sum(axis=1, keepdims=True)
        self._acc_freq_hz = rng.uniform(0.3, 0.8, size=3)
        self._q = quat_normalise(tuple(rng.normal(size=4)))  # type: ignore[arg-type]
        self._t_s = 0.0

    def _envelope(self, t_s: float) -> float:
        """1 while moving, 0 while paused, with 0.5 s raised-cosine ramps so rates stay smooth."""
        p = self.params
        if p.pause_s <= 0:
            return 1.0
        period = p.move_s + p.pause_s
        u = t_s % period
        ramp = min(0.5, p.move_s / 2)
        if u >= p.move_s:
            return 0.0
        if u < ramp:
            return 0.5 - 0.5 * math.cos(math.pi * u / ramp)
        if u > p.move_s - ramp:
            return 0.5 - 0.5 * math.cos(math.pi * (p.move_s - u) / ramp)
        return 1.0

    def rate_dps(self, t_s: float) -> np.ndarray:
        waves = self._amp * np.sin(2 * math.pi * self._freq_hz * t_s + self._phase)
        return self.params.peak_rate_dps * self._envelope(t_s) * waves.sum(axis=1)

    def step(self, dt_s: float) -> MotionState:
        # Midpoint rate over the step keeps the integration second-order accurate.
        omega_mid = self.rate_dps(self._t_s + 0.5 * dt_s)
        dq = quat_from_rotvec(*(float(c) for c in np.radians(omega_mid) * dt_s))
        self._q = quat_normalise(quat_mul(self._q, dq))
        self._t_s += dt_s
        omega = self.rate_dps(self._t_s)
        env = self._envelope(self._t_s)
        acc = self.params.lin_accel_g * env * np.sin(2 * math.pi * self._acc_freq_hz * self._t_s)
        return MotionState(
            self._t_s,
            self._q,
            (float(omega[0]), float(omega[1]), float(omega[2])),
            (float(acc[0]), float(acc[1]), float(acc[2])),
        )
