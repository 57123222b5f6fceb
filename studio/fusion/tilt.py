"""3-DOF accelerometer tilt (NXP Q3, 3DOF_G_BASIC): roll and pitch from gravity, low-passed, yaw forced to 0."""

from __future__ import annotations

from dataclasses import dataclass

from studio.fusion import frames
from studio.fusion.constructions import tilt_matrix
from studio.fusion.estimator import ClockParams, Estimator
from studio.fusion.lowpass import LowPassedEstimator
from studio.samples import Orientation, Sample


@dataclass(frozen=True)
class TiltParams:
    """tau_s: orientation low-pass time constant, default 1.0 s (NXP). Raising it smooths vibration but lags."""

    tau_s: float = 1.0


class Tilt(LowPassedEstimator, Estimator):
    name = "tilt"
    sensor = "accel_g"

    def __init__(self, frame: str = "NED", params: TiltParams | None = None, clock: ClockParams | None = None):
        self.params = params or TiltParams()
        self._setup_lowpass(self.params.tau_s)
        super().__init__(frame, clock)

    def device_vector(self, v):
        return frames.device_accel(self.frame, v)

    def matrix(self, g_device):
        return tilt_matrix(self.frame, g_device)

    def update(self, sample: Sample) -> Orientation | None:
        result = self.filtered(sample)
        if result is None:
            return None
        t, q = result
        roll, pitch, _, _ = frames.angles_from_quat(self.frame, q)
        return self._orientation(t, q, (roll, pitch, 0.0, 0.0), omega_dps=self.lpf.omega_dps)
