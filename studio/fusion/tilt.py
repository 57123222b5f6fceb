"""3-DOF accelerometer tilt (NXP Q3, 3DOF_G_BASIC): roll and pitch from gravity, low-passed, yaw forced to 0."""

from __future__ import annotations

from dataclasses import dataclass

from studio.fusion import frames
from studio.fusion.constructions import tilt_matrix
from studio.fusion.estimator import ClockParams, Estimator, finite_or_none
from studio.fusion.lowpass import OrientationLowPass
from studio.fusion.rotations import quat_from_nxp_matrix
from studio.samples import Orientation, Sample


@dataclass(frozen=True)
class TiltParams:
    """tau_s: orientation low-pass time constant, default 1.0 s (NXP). Raising it smooths vibration but lags."""

    tau_s: float = 1.0


class Tilt(Estimator):
    name = "tilt"

    def __init__(self, frame: str = "NED", params: TiltParams | None = None, clock: ClockParams | None = None):
        self.params = params or TiltParams()
        self.lpf = OrientationLowPass(self.params.tau_s)
        super().__init__(frame, clock)

    def reset(self) -> None:
        super().reset()
        self.lpf.reset()

    def update(self, sample: Sample) -> Orientation | None:
        acc, bad = finite_or_none(sample.accel_g)
        if bad:
            self.dropped["accel"] += 1
        if acc is None:
            return None
        step = self.clock.step(sample.t_s)
        if step is None:
            self.dropped["time"] += 1
            return None
        t, dt = step
        q = self.lpf.update(quat_from_nxp_matrix(tilt_matrix(self.frame, frames.device_accel(self.frame, acc))), dt)
        roll, pitch, _, _ = frames.angles_from_quat(self.frame, q)
        return self._orientation(t, q, {"omega_dps": self.lpf.omega_dps}, (roll, pitch, 0.0, 0.0))
