"""3-DOF magnetometer 2-D compass (NXP Q3M, 3DOF_B_BASIC): heading from the field, board assumed flat."""

from __future__ import annotations

from dataclasses import dataclass

from studio.fusion import frames
from studio.fusion.constructions import mag2d_matrix
from studio.fusion.estimator import ClockParams, Estimator, finite_or_none
from studio.fusion.lowpass import OrientationLowPass
from studio.fusion.rotations import quat_from_nxp_matrix
from studio.samples import Orientation, Sample


@dataclass(frozen=True)
class Compass2dParams:
    """tau_s: orientation low-pass time constant, default 7.0 s (NXP). Lowering it follows turns faster, noisier."""

    tau_s: float = 7.0


class Compass2d(Estimator):
    name = "compass2d"

    def __init__(self, frame: str = "NED", params: Compass2dParams | None = None,
                 clock: ClockParams | None = None):
        self.params = params or Compass2dParams()
        self.lpf = OrientationLowPass(self.params.tau_s)
        super().__init__(frame, clock)

    def reset(self) -> None:
        super().reset()
        self.lpf.reset()

    def update(self, sample: Sample) -> Orientation | None:
        mag, bad = finite_or_none(sample.mag_ut)
        if bad:
            self.dropped["mag"] += 1
        if mag is None:
            return None
        step = self.clock.step(sample.t_s)
        if step is None:
            self.dropped["time"] += 1
            return None
        t, dt = step
        q = self.lpf.update(quat_from_nxp_matrix(mag2d_matrix(self.frame, frames.device_vec(self.frame, mag))), dt)
        return self._orientation(t, q, {"omega_dps": self.lpf.omega_dps})
