"""6-DOF accelerometer + magnetometer eCompass (NXP Q6MA, 6DOF_GB_BASIC) with NXP's orientation low-pass."""

from __future__ import annotations

import math
from dataclasses import dataclass

from studio.estimator_state import ECompassReading
from studio.fusion import frames
from studio.fusion.constructions import ecompass_matrix
from studio.fusion.estimator import ClockParams, Estimator, finite_or_none
from studio.fusion.lowpass import OrientationLowPass
from studio.rotations import quat_from_nxp_matrix
from studio.samples import Orientation, Sample


@dataclass(frozen=True)
class ECompassParams:
    """tau_s: orientation low-pass time constant, default 7.0 s (NXP); 0 gives the raw eCompass.

    Raising it smooths noise and magnetic wobble, but small slow turns lag (large ones pass faster).
    """

    tau_s: float = 7.0


class ECompass(Estimator):
    """Tilt-compensated compass. Accelerometer and magnetometer may arrive in different samples:
    the latest reading of each is used (a sample with either one runs the construction)."""

    name = "ecompass"

    def __init__(self, frame: str = "NED", params: ECompassParams | None = None,
                 clock: ClockParams | None = None) -> None:
        self.params = params or ECompassParams()
        self.lpf = OrientationLowPass(self.params.tau_s)
        self._acc = None
        self._mag = None
        super().__init__(frame, clock)

    def reset(self) -> None:
        super().reset()
        self.lpf.reset()
        self._acc = None
        self._mag = None

    def update(self, sample: Sample) -> Orientation | None:
        acc, bad_a = finite_or_none(sample.accel_g)
        mag, bad_m = finite_or_none(sample.mag_ut)
        self.dropped["accel"] += bad_a
        self.dropped["mag"] += bad_m
        if acc is not None:
            self._acc = frames.device_accel(self.frame, acc)
        if mag is not None:
            self._mag = frames.device_vec(self.frame, mag)
        if (acc is None and mag is None) or self._acc is None or self._mag is None:
            return None
        step = self.clock.step(sample.t_s)
        if step is None:
            self.dropped["time"] += 1
            return None
        t, dt = step
        r, delta, ok = ecompass_matrix(self.frame, self._acc, self._mag)
        if not ok:
            if self.lpf.q is None:
                return None
            q = self.lpf.q  # degenerate reading (free fall, field along gravity): hold the last pose
        else:
            q = self.lpf.update(quat_from_nxp_matrix(r), dt)
        g = self._acc
        b = self._mag
        reading = ECompassReading(delta_deg=delta, field_ut=math.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]),
                                  accel_norm_g=math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]))
        return self._orientation(t, q, ecompass=reading, omega_dps=self.lpf.omega_dps)
