"""The simulated board speaking MotionCal's text protocol, like NXPMotionSense's CalibrateSensors or Adafruit's sketch.

Every reading becomes a `Raw:` line at MotionCal's scales (8192/g, 16 per °/s, 10 per µT); the
Adafruit flavour also prints a `Uni:` line and computes Raw: the way its sketch does
(`int(a·8192/9.8)`, truncation). A 68-byte calibration packet received through `on_host_bytes` is
stored (as float32, like the board) and echoed as `Cal1:` (3 decimals) and `Cal2:` (4 decimals)
after the next reading; the echoes also repeat on the sketch's cadence (Cal1 at line 50, Cal2 at
line 100, of every 100).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_protocol import motioncal as mc
from studio.simulator.reading import SensorScales, SimReading


@dataclass(frozen=True, slots=True)
class MotionCalBoardParams:
    """Which firmware the emulated board runs."""

    firmware: str = "nxpmotionsense"
    """"nxpmotionsense" (offsets in g and °/s) or "adafruit" (m/s² and rad/s, prints Uni: too)."""


class MotionCalEmulator:
    """Encodes SimReadings as MotionCal text; stores and echoes calibration packets."""

    dialect = "motioncal"

    def __init__(self, params: MotionCalBoardParams = MotionCalBoardParams()) -> None:
        if params.firmware not in mc.FIRMWARE_UNITS:
            raise ValueError(f"unknown firmware {params.firmware!r}; choose one of {', '.join(mc.FIRMWARE_UNITS)}")
        self.params = params
        self.receiver = mc.CalibrationReceiver()
        self.calibration = mc.CalibrationPacket()  # the sketches' defaults: zero offsets, identity, B = 50 µT
        self.received: list[mc.CalibrationPacket] = []
        self._loopcount = 0
        self.rate_hz: float | None = None

    def hello(self, board_name: str, rate_hz: float, scales: SensorScales | None = None) -> bytes:
        """CalibrateSensors prints nothing before its first Raw: line."""
        self.rate_hz = float(rate_hz)
        return b""

    def on_host_bytes(self, data: bytes) -> bytes:
        """Collects calibration packets; the echo follows the next reading, as in the sketch's loop."""
        for packet in self.receiver.feed(data):
            self.calibration = packet
            self.received.append(packet)
            self._loopcount = 10000  # what CalibrateSensors does after writeCalibration
        return b""

    def encode(self, reading: SimReading) -> bytes:
        out = [self._raw_line(reading)]
        if self.params.firmware == "adafruit":
            out.append(mc.format_uni(tuple(a * mc.STANDARD_GRAVITY_MS2 for a in reading.accel_g),
                                     tuple(math.radians(g) for g in reading.gyro_dps), reading.mag_ut))
        self._loopcount += 1
        if self._loopcount == 50 or self._loopcount > 100:
            out.append(mc.format_cal1(self.calibration.cal1_values()))
            self._loopcount += 1
        if self._loopcount >= 100:
            out.append(mc.format_cal2(self.calibration.cal2_values()))
            self._loopcount = 0
        return b"".join(out)

    def _raw_line(self, r: SimReading) -> bytes:
        clip = lambda v: max(-32768, min(32767, v))  # noqa: E731 - int16 like the boards' variables
        if self.params.firmware == "adafruit":
            # The Adafruit sketch: int(m/s² · 8192 / 9.8), int(rad/s · 57.2958 · 16), int(µT · 10).
            a = [clip(int(v * mc.STANDARD_GRAVITY_MS2 * 8192 / 9.8)) for v in r.accel_g]
            g = [clip(int(math.radians(v) * 57.29577793 * 16)) for v in r.gyro_dps]
            m = [clip(int(v * 10)) for v in r.mag_ut]
        else:
            a = [clip(round(v * mc.RAW_ACCEL_COUNTS_PER_G)) for v in r.accel_g]
            g = [clip(round(v * mc.RAW_GYRO_COUNTS_PER_DPS)) for v in r.gyro_dps]
            m = [clip(round(v * mc.RAW_MAG_COUNTS_PER_UT)) for v in r.mag_ut]
        return mc.format_raw(a, g, m)
