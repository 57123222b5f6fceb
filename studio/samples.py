"""Value types that cross the studio's layers: samples, board info, orientations and device events.

Every value here is a frozen dataclass. Vectors are plain tuples of floats in the board's own
right-handed axes; a `Sample` reads +1 g on the axis pointing up when the board lies still
(specific force, not gravity). Quaternions are always (w, x, y, z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from studio.estimator_state import NO_FLAGS, ECompassReading, Flags, KalmanState, MagStatus, ReferenceState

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


KEY_SOURCES = ("board id", "USB serial number", "USB VID/PID and port", "simulator profile and seed",
               "board name only", "the recording's board")
"""How a board's calibration key was chosen (`BoardIdentity.source`), in words for people."""


def _key_part(text: Any) -> str:
    return "".join(c if c.isalnum() else "_" for c in str(text))


def _key(*parts: Any) -> str:
    """A file-name-safe key: the parts joined with '-', anything but letters and digits turned into '_'."""
    return "-".join(_key_part(p) for p in parts if p is not None and p != "")


@dataclass(frozen=True, slots=True)
class BoardIdentity:
    """Who a board is, for storing its calibrations: the key, and how it was chosen."""

    key: str
    """File-name-safe: letters, digits, '_' and '-'."""
    source: str
    """One of KEY_SOURCES."""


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
    board_id_is_unique: bool = True
    """True when `board_id` tells one unit from another (the native Hello's id, a hash of the MCU's unique
    id); False when it only names the model (NXP's board byte: every FRDM-K64F sends 5)."""

    @property
    def key(self) -> str:
        """What the board alone says about who it is: dialect, name and board id (file-name-safe).

        It tells boards apart only when the board reports a unique id; calibrations are stored under
        `identity(link).key`, which also uses what the link knows.
        """
        return _key(self.dialect, self.name or "board", self.board_id)

    def identity(self, link: Any = None) -> BoardIdentity:
        """The key calibrations of this board are stored under, from the board and its link.

        link: the transport's `TransportInfo` (or anything with `kind`, `url`, `vid`, `pid`,
        `serial_number` and `extra`), or None. In order of preference:
        - a replay:// link of a recording that names its board (`board_key` in its header): that key ("the
          recording's board"), so a session recorded calibrated replays with the same calibrations; an
          older recording of the simulator: the key its sim:// URL gives, as below;
        - a sim:// link: the simulator's profile and seed (and noise seed, when given), e.g.
          `native-SimBoard-tumble-seed7` ("simulator profile and seed"): every simulated board reports the
          same ids, so the board id would put every profile and seed under one key;
        - a board id that tells units apart: `key` ("board id");
        - the link's USB serial number, e.g. `motioncal-usb-16c0_0483-sn-1234560` ("USB serial number");
        - its USB VID/PID and port, e.g. `motioncal-usb-1a86_7523-at-dev_ttyUSB0` ("USB VID/PID and port":
          the same board in another port is another key, and two such boards swapped between ports swap keys);
        - else `key` ("board name only": every board of that name and dialect shares it).
        """
        extra = getattr(link, "extra", None) or {}
        if getattr(link, "kind", None) == "replay" and extra.get("recorded_board_key"):
            # a replay is the recorded board again: its calibrations, not a key of the replayed stream's own
            return BoardIdentity(str(extra["recorded_board_key"]), "the recording's board")
        if getattr(link, "kind", None) in ("sim", "replay") and "sim_profile" in extra:
            return BoardIdentity(_key(self.dialect, extra.get("sim_name") or "SimBoard", extra["sim_profile"],
                                      f"seed{extra.get('sim_seed', 0)}",
                                      f"noise{extra['sim_noise_seed']}" if extra.get("sim_noise_seed") is not None
                                      else None), "simulator profile and seed")
        if self.board_id is not None and self.board_id_is_unique:
            return BoardIdentity(self.key, "board id")
        vid, pid = getattr(link, "vid", None), getattr(link, "pid", None)
        usb = f"{vid:04x}_{pid:04x}" if isinstance(vid, int) and isinstance(pid, int) else None
        serial = getattr(link, "serial_number", None)
        if serial is not None and str(serial).strip():
            return BoardIdentity(_key(self.dialect, "usb", usb, "sn", str(serial).strip()), "USB serial number")
        if usb is not None:
            port = extra.get("path") or _location(getattr(link, "url", "") or "")
            if isinstance(port, (bytes, bytearray)):
                port = port.decode("utf-8", "replace")
            return BoardIdentity(_key(self.dialect, "usb", usb, "at", str(port).strip("/") or "port"),
                                 "USB VID/PID and port")
        return BoardIdentity(self.key, "board name only")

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
    flags: Flags = NO_FLAGS
    """What the estimator is doing now: at rest, accelerometer ignored, turning fast, Fusion's own flags."""
    mag_status: MagStatus | None = None
    """The magnetometer's use for the heading (every 9-D estimator that judges the field), else None."""
    gyro_offset_dps: Vec3 | None = None
    """The estimator's gyro offset estimate in the frame's device axes (Kalman and reference algorithms)."""
    kalman: KalmanState | None = None
    """The Kalman filters' internals (kalman6, kalman9)."""
    reference: ReferenceState | None = None
    """The reference libraries' figures (vqf, fusion and their 6-D forms)."""
    ecompass: ECompassReading | None = None
    omega_dps: Vec3 | None = None
    """NXP's virtual gyro of the orientation low-pass (tilt, compass2d, ecompass)."""
    altitude_m: float | None = None
    temperature_c: float | None = None
    """The altitude estimator's filtered height and temperature."""
    android_get_orientation_deg: Mapping[str, float] | None = None
    """SensorManager.getOrientation's azimuth, pitch and roll (Android frame only)."""
    dropped: int = 0
    """Non-finite readings the estimator dropped so far."""


def _location(url: str) -> str:
    """The port part of a device URL: `serial:///dev/ttyACM0?baud=…` → `/dev/ttyACM0`, `COM3` → `COM3`."""
    rest = url.split("://", 1)[1] if "://" in url else url
    return rest.split("?", 1)[0]


def _list_or_none(v: tuple[float, ...] | None) -> list[float] | None:
    return None if v is None else [float(c) for c in v]
