"""Exporting a magnetic calibration to boards: the MotionCal / Adafruit 68-byte calibration packet.

The wire format lives in `firmware_protocol.motioncal` (signature 0x75 0x54, 16 little-endian float32:
accel offsets, gyro offsets, hard iron V (µT), B (µT), invW diagonal, invW [0][1], [0][2], [1][2];
CRC-16 poly 0xA001 init 0xFFFF over bytes 0–65, low byte first). This module only maps a
`MagCalibration` onto it, so there is one encoder in the project.

Units of the accel/gyro slots depend on the firmware: NXPMotionSense subtracts g and °/s, the Adafruit
library m/s² and rad/s. Offsets are taken here in g and °/s and converted for `firmware="adafruit"`.
MotionCal itself always sends zeros.

The packet assumes a symmetric invW (the NXP solvers only produce symmetric ones); for any other matrix
its symmetric part is sent.
"""

from __future__ import annotations

import math
from typing import Sequence

from firmware_protocol.motioncal import (
    CalibrationPacket,
    encode_calibration_packet,
    make_calibration_packet,
)
from studio.calibration.magnetic import MagCalibration

PACKET_SIZE = 68


def calibration_packet(cal: MagCalibration, accel_offset_g: Sequence[float] = (0.0, 0.0, 0.0),
                       gyro_offset_dps: Sequence[float] = (0.0, 0.0, 0.0),
                       firmware: str = "nxpmotionsense") -> CalibrationPacket:
    """The packet's 16 values for `cal` (raises ValueError on non-finite values or a wrong length)."""
    w = cal.soft_iron_inv
    sym = tuple(tuple(0.5 * (w[i][j] + w[j][i]) for j in range(3)) for i in range(3))
    acc, gyr = tuple(accel_offset_g), tuple(gyro_offset_dps)
    if len(acc) != 3 or len(gyr) != 3:
        raise ValueError("accel_offset_g and gyro_offset_dps need 3 values each")
    packet = make_calibration_packet(cal.hard_iron_ut, sym, cal.field_ut, acc, gyr, firmware)
    if not all(math.isfinite(v) for v in packet.floats):
        raise ValueError("a calibration value is not finite")
    return packet


def motioncal_packet(cal: MagCalibration, accel_offset_g: Sequence[float] = (0.0, 0.0, 0.0),
                     gyro_offset_dps: Sequence[float] = (0.0, 0.0, 0.0), firmware: str = "nxpmotionsense") -> bytes:
    """The 68-byte MotionCal/Adafruit calibration packet for `cal` (offsets in g and °/s)."""
    return encode_calibration_packet(calibration_packet(cal, accel_offset_g, gyro_offset_dps, firmware))
