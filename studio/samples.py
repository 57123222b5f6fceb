"""Value types that cross the studio's layers: samples, board info, orientations and device events.

Every value here is a frozen dataclass. Vectors are plain tuples of floats in the board's own
right-handed axes; a `Sample` reads +1 g on the axis pointing up when the board lies still
(specific force, not gravity). Quaternions are always (w, x, y, z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def vec3_or_none(v: Any) -> Vec3 | None:
    """A 3-tuple of floats, or None when `v` is None."""
    if v is None:
        return None
    x, y, z = v
    return (float(x), float(y), float(z))


def is_finite_vec(v: Vec3 | None) -> bool:
    """True when `v` is present and every component is finite."""
    return v is not None and all(math.isfinite(c) for c in v)


@dataclass(frozen=True, slots=True)
class Sample:
    """One timestamped reading of the board's sensors, in physical units and board axes.

    Any sensor may be missing (None): magnetometers and gyros often run at other rates.
    """

    t_s: float | None
    """Board time in seconds, unwrapped, counted from the first message of the stream (None: unknown)."""
    seq: int | None = None
    """The board's sequence number, when its protocol carries one."""
    accel_g: Vec3 | None = None
    """Specific force in g: +1 g on the up axis at rest."""
    gyro_dps: Vec3 | None = None
    """Angular rate in degrees per second, right-handed about each board axis."""
    mag_ut: Vec3 | None = None
    """Magnetic flux density in microtesla."""
    pressure_pa: float | None = None
    temperature_c: float | None = None
    quat_wxyz: Quat | None = None
    """An orientation computed on the board (normalised, the board's own convention)."""
    host_t_s: float | None = None
    """Host monotonic time in seconds when the bytes carrying this sample were read."""

    def to_json(self) -> dict[str, Any]:
        """The `sample` object of the `studio decode --format jsonl` contract."""
        return {
            "kind": "sample",
            "t_s": self.t_s,
            "seq": self.seq,
            "accel_g": _list_or_none(self.accel_g),
            "gyro_dps": _list_or_none(self.gyro_dps),
            "mag_ut": _list_or_none(self.mag_ut),
            "pressure_pa": self.pressure_pa,
            "temperature_c": self.temperature_c,
            "quat_wxyz": _list_or_none(self.quat_wxyz),
        }


@dataclass(frozen=True, slots=True)
class BoardInfo:
    """What a board says about itself (native Hello, NXP debug/flags, HID descriptor)."""

    dialect: str
    """Wire protocol: native, nxp, motioncal or hid."""
    name: str = ""
    board_id: int | None = None
    shield_id: int | None = None
    firmware: str = ""
    firmware_build: int | None = None
    rate_hz: float | None = None
    frame: str | None = None
    """The board's own frame for on-board fusion: NED, Android or Win8 (None: not stated)."""
    sensors: tuple[str, ...] = ()
    extra: Mapping[str, Any] = field(default_factory=dict)

    @property
    def key(self) -> str:
        """A file-name-safe identity used to store calibrations per board."""
        parts = [self.dialect, self.name or "board"]
        if self.board_id is not None:
            parts.append(str(self.board_id))
        return "-".join("".join(c if c.isalnum() else "_" for c in p) for p in parts)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "kind": "board_info",
            "dialect": self.dialect,
            "name": self.name,
            "board_id": self.board_id,
            "shield_id": self.shield_id,
            "firmware": self.firmware,
            "firmware_build": self.firmware_build,
            "rate_hz": self.rate_hz,
            "frame": self.frame,
            "sensors": list(self.sensors),
        }
        out.update(self.extra)
        return out


@dataclass(frozen=True, slots=True)
class Event:
    """Anything a device reports that is not a sample: angles, altitude, mag_cal, cal_echo, log, error...

    `fields` is JSON-ready; `to_json()` gives the decode contract's object with `kind` first.
    """

    kind: str
    t_s: float | None = None
    fields: Mapping[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind}
        if self.t_s is not None or "t_s" not in self.fields:
            out["t_s"] = self.t_s
        out.update(self.fields)
        return out


@dataclass(frozen=True, slots=True)
class Orientation:
    """One estimator's output for one sample, presented in one frame's conventions."""

    t_s: float | None
    algorithm: str
    frame: str
    quat_wxyz: Quat
    """Rotates device-frame vectors into the global frame (NED for NED, ENU for Android and Win8)."""
    roll_deg: float
    pitch_deg: float
    yaw_deg: float
    compass_deg: float
    extras: Mapping[str, Any] = field(default_factory=dict)
    """Estimator state worth showing: gyro offset, rejection flags, errors (JSON-ready)."""


def _list_or_none(v: tuple[float, ...] | None) -> list[float] | None:
    return None if v is None else [float(c) for c in v]
