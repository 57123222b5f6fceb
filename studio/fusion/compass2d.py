"""3-DOF magnetometer 2-D compass (NXP Q3M, 3DOF_B_BASIC): heading from the field, board assumed flat."""

from __future__ import annotations

from dataclasses import dataclass

from studio.fusion import frames
from studio.fusion.constructions import mag2d_matrix
from studio.fusion.estimator import ClockParams, Estimator
from studio.fusion.lowpass import LowPassedEstimator
from studio.samples import Orientation, Sample


@dataclass(frozen=True)
class Compass2dParams:
    """tau_s: orientation low-pass time constant, default 7.0 s (NXP). Lowering it follows turns faster, noisier."""

    tau_s: float = 7.0


class Compass2d(LowPassedEstimator, Estimator):
    name = "compass2d"
    sensor = "mag_ut"

    def __init__(self, frame: str = "NED", params: Compass2dParams | None = None,
                 clock: ClockParams | None = None):
        self.params = params or Compass2dParams()
        self._setup_lowpass(self.params.tau_s)
        super().__init__(frame, clock)

    def device_vector(self, v):
        return frames.device_vec(self.frame, v)

    def matrix(self, b_device):
        return mag2d_matrix(self.frame, b_device)

    def update(self, sample: Sample) -> Orientation | None:
        result = self.filtered(sample)
        if result is None:
            return None
        t, q = result
        return self._orientation(t, q, omega_dps=self.lpf.omega_dps)
