"""1-DOF pressure altitude (NXP 1DOF_P_BASIC): barometric height and temperature, low-passed with τ = 1.5 s.

Height is the ISA troposphere formula h = T0/L · (1 − (p/p0)^(R·L/(g0·M))) with T0 = 288.15 K,
L = 0.0065 K/m, p0 = 101325 Pa, g0 = 9.80665 m/s², M = 0.0289644 kg/mol, R = 8.3144598 J/(mol·K):
h = 44330.8 · (1 − (p/p0)^0.190263) m (Android's getAltitude uses 44330 and 1/5.255). The result is an
`Orientation` with the identity quaternion and zero angles (altitude says nothing about attitude); the
values are in `Orientation.altitude_m` and `Orientation.temperature_c`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from studio.fusion.estimator import ClockParams, Estimator
from studio.fusion.lowpass import ScalarLowPass
from studio.rotations import IDENTITY
from studio.samples import Orientation, Sample

_T0_K = 288.15
_LAPSE_K_PER_M = 0.0065
_EXPONENT = 8.3144598 * _LAPSE_K_PER_M / (9.80665 * 0.0289644)


def pressure_altitude_m(pressure_pa: float, sea_level_pa: float = 101325.0) -> float:
    """ISA pressure altitude in metres."""
    return _T0_K / _LAPSE_K_PER_M * (1.0 - (pressure_pa / sea_level_pa) ** _EXPONENT)


@dataclass(frozen=True)
class AltitudeParams:
    """tau_s: low-pass time constant, default 1.5 s (NXP). Raising it steadies the height but lags climbs.
    sea_level_pa: reference pressure p0, default 101325 Pa; set the local QNH for true height above sea level.
    """

    tau_s: float = 1.5
    sea_level_pa: float = 101325.0


class Altitude(Estimator):
    name = "altitude"
    extra_columns = ("altitude_m", "temperature_c")

    def __init__(self, frame: str = "NED", params: AltitudeParams | None = None,
                 clock: ClockParams | None = None) -> None:
        self.params = params or AltitudeParams()
        self.height = ScalarLowPass(self.params.tau_s)
        self.temp = ScalarLowPass(self.params.tau_s)
        super().__init__(frame, clock)

    def reset(self) -> None:
        super().reset()
        self.height.reset()
        self.temp.reset()

    def update(self, sample: Sample) -> Orientation | None:
        p = sample.pressure_pa
        if p is None:
            return None
        if not (math.isfinite(p) and p > 0.0):
            self.dropped["pressure"] += 1
            return None
        step = self.clock.step(sample.t_s)
        if step is None:
            self.dropped["time"] += 1
            return None
        t, dt = step
        h = self.height.update(pressure_altitude_m(p, self.params.sea_level_pa), dt)
        tc = sample.temperature_c
        if tc is not None and math.isfinite(tc):
            self.temp.update(tc, dt)
        return Orientation(t, self.name, self.frame, IDENTITY, 0.0, 0.0, 0.0, 0.0, altitude_m=h,
                           temperature_c=self.temp.value, dropped=self.skipped)
