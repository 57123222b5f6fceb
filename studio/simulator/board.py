"""The simulated board: a motion, a sensor model and a clock, stepped one sample at a time.

It is a product feature (demos, tests, trying the studio without hardware): seeded and
deterministic, it exposes its truth (orientation, biases, iron) so results can be checked.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field, replace

import numpy as np

from studio.calibration.magnetic import MagCalibration
from studio.rotations import quat_conj, quat_mul, quat_normalise, quat_rotate
from studio.simulator.motion import MotionState, Spin, Still, Tumble, TumbleParams
from studio.simulator.reading import SimReading
from studio.simulator.sensors import SensorModel, SensorModelParams


@dataclass(frozen=True, slots=True)
class BoardParams:
    """How the simulated board runs."""

    profile: str = "tumble"
    """Motion and sensor set: see PROFILES."""
    seed: int = 0
    rate_hz: float = 100.0
    """Nominal sample rate, Hz (default 100)."""
    jitter_us: float = 20.0
    """Std of the board's sample-time jitter, µs (default 20; 0 gives a perfect clock)."""
    name: str = "SimBoard"
    sensors: SensorModelParams = field(default_factory=SensorModelParams)
    mount_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    """How this board sits on the moving rig: its pose is the rig's ⊗ mount (identity: the rig's own axes).
    Two boards with one `seed` and different mounts see the same motion, as on one rigid mount."""
    noise_seed: int | None = None
    """Seed of the sensor noise (None: `seed`); give each board on a shared rig its own."""


_PHONE_SOFT_IRON = ((1.12, 0.06, -0.08), (0.06, 0.88, 0.04), (-0.08, 0.04, 1.05))

PROFILES: dict[str, str] = {
    "tumble": "slow tumbling over all orientations with pauses; mild hard/soft iron",
    "still": "at rest, flat and face up, board y pointing north",
    "spin": "spinning about the board z axis at 30 °/s while flat",
    "phone": "tumbling inside a phone: |V| ≈ 1000 µT hard iron, strong soft iron",
    "clean": "tumbling with no iron, offsets or gyro bias (an ideal part)",
}


def _profile_sensors(profile: str, base: SensorModelParams) -> SensorModelParams:
    if profile == "phone":
        return replace(base, hard_iron_ut=(610.0, -520.0, 590.0), soft_iron=_PHONE_SOFT_IRON, mag_range_ut=3000.0)
    if profile == "clean":
        eye = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
        return replace(base, hard_iron_ut=(0.0, 0.0, 0.0), soft_iron=eye, gyro_bias_dps=(0.0, 0.0, 0.0),
                       accel_offset_g=(0.0, 0.0, 0.0))
    return base


def sim_board_id(params: BoardParams) -> int:
    """The 32-bit board id a simulated native board announces in its Hello: a hash of its name, profile,
    seed and noise seed, so that each simulated board is a board of its own wherever its bytes go (a pty
    bridge, a recording), as the native protocol asks ("unique per board; keys stored calibrations")."""
    text = f"{params.name}/{params.profile}/{params.seed}/{params.noise_seed}"
    return zlib.crc32(text.encode("utf-8")) & 0xFFFFFFFF


class SimBoard:
    """Steps the truth and draws readings; `step()` returns the next `SimReading`."""

    def __init__(self, params: BoardParams = BoardParams()) -> None:
        if params.profile not in PROFILES:
            raise ValueError(f"unknown simulator profile {params.profile!r}; choose one of {', '.join(PROFILES)}")
        if not (0.1 <= params.rate_hz <= 10000):
            raise ValueError(f"simulator rate {params.rate_hz} Hz is outside 0.1..10000 Hz")
        self.params = params
        self.sensor_params = _profile_sensors(params.profile, params.sensors)
        self._rng = np.random.default_rng(params.seed if params.noise_seed is None else params.noise_seed)
        self.sensors = SensorModel(self.sensor_params, params.rate_hz, self._rng)
        if params.profile == "still":
            self.motion = Still()
        elif params.profile == "spin":
            self.motion = Spin()
        else:
            self.motion = Tumble(seed=params.seed, params=TumbleParams())
        self._seq = 0
        self.truth: MotionState | None = None

    @property
    def period_s(self) -> float:
        return 1.0 / self.params.rate_hz

    def _mounted(self, state: MotionState) -> MotionState:
        m = self.params.mount_wxyz
        if m == (1.0, 0.0, 0.0, 0.0):
            return state
        omega = quat_rotate(quat_conj(m), state.gyro_dps)  # rig axes → this board's axes
        return MotionState(state.t_s, quat_normalise(quat_mul(state.quat_wxyz, m)), omega,
                           state.lin_accel_enu_g)

    def step(self) -> SimReading:
        self.truth = self._mounted(self.motion.step(self.period_s))
        jitter = self._rng.normal(0.0, self.params.jitter_us) if self.params.jitter_us > 0 else 0.0
        t_us = int(round(self.truth.t_s * 1e6 + jitter))
        reading = self.sensors.read(self.truth, self._seq, t_us)
        self._seq += 1
        return reading

    def magnetic_calibration(self) -> MagCalibration:
        """The magnetometer calibration this board needs, from its own iron: invW = W⁻¹ scaled to unit
        determinant and B = |B_earth| / ∛det(W⁻¹), so invW·(raw − V) is the earth's field up to noise."""
        s = self.sensor_params
        inv_w = np.linalg.inv(np.asarray(s.soft_iron, dtype=float))
        scale = float(np.cbrt(np.linalg.det(inv_w)))
        unit = inv_w / scale
        return MagCalibration(model=10, hard_iron_ut=tuple(float(v) for v in s.hard_iron_ut),
                              soft_iron_inv=tuple(tuple(float(c) for c in row) for row in unit),
                              field_ut=s.field_ut / scale, fit_error_pct=0.0, gaps_pct=0.0, variance_pct=0.0,
                              wobble_pct=0.0, inclination_deg=s.inclination_deg)

    def readings(self, n: int) -> list[SimReading]:
        return [self.step() for _ in range(n)]

    def duration_samples(self, seconds: float) -> int:
        return int(math.ceil(seconds * self.params.rate_hz))
