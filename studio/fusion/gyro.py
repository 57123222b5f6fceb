"""3-DOF gyro integration (NXP Q3G, 3DOF_Y_BASIC): starts at identity, no offset estimate, drifts without bound."""

from __future__ import annotations

import math

from studio.fusion import frames
from studio.fusion.estimator import Estimator, finite_or_none
from studio.rotations import IDENTITY, quat_from_rotvec, quat_mul, quat_normalise
from studio.samples import Orientation, Sample

_RAD = math.pi / 180.0


class GyroIntegrator(Estimator):
    name = "gyro"

    def reset(self) -> None:
        super().reset()
        self.q = IDENTITY
        self.rate_dps: tuple[float, float, float] | None = None

    def __init__(self, frame: str = "NED", clock=None) -> None:
        super().__init__(frame, clock)
        self.q = IDENTITY
        self.rate_dps = None

    def update(self, sample: Sample) -> Orientation | None:
        gyr, bad = finite_or_none(sample.gyro_dps)
        if bad:
            self.dropped["gyro"] += 1
        if gyr is None and self.rate_dps is None:
            return None
        step = self.clock.step(sample.t_s)
        if step is None:
            self.dropped["time"] += 1
            return None
        t, dt = step
        if gyr is not None:
            # the reading over the interval ending at this sample; a sample without one holds the last rate
            self.rate_dps = frames.device_vec(self.frame, gyr)
        w = self.rate_dps
        k = dt * _RAD
        self.q = quat_normalise(quat_mul(self.q, quat_from_rotvec(w[0] * k, w[1] * k, w[2] * k)))
        return self._orientation(t, self.q)
