"""One frozen dataclass per packet of spec.PACKETS, with the same field names, in the same order.

Integers are Python ints, `float` fields are floats (binary32 on the wire, so a decoded value is the
nearest binary32), arrays are tuples and `char` fields are str (UTF-8; truncated to the field size on
encode). Defaults are the table's versioning defaults. `tests/test_native_protocol.py` and
`python -m firmware_protocol check` verify that these classes match the table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Union

Int3 = tuple[int, int, int]
Float3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Hello:
    """Who the board is and how to read it (scales in counts per unit, axis maps, rate)."""

    ID: ClassVar[int] = 0x01
    protocol_version: int
    schema_hash: int
    board_id: int
    board_name: str
    firmware_version: str
    sensors: int
    sample_rate_hz: float
    accel_counts_per_g: float
    gyro_counts_per_dps: float
    mag_counts_per_ut: float
    pressure_counts_per_pa: float = 4.0
    temperature_counts_per_c: float = 256.0
    temperature_offset_c: float = 0.0
    accel_axes: Int3 = (1, 2, 3)
    gyro_axes: Int3 = (1, 2, 3)
    mag_axes: Int3 = (1, 2, 3)
    fusion_frame: int = 0


@dataclass(frozen=True, slots=True)
class RawImu:
    """One inertial sample in counts; `t_us` wraps at 2^32, `seq` at 2^16."""

    ID: ClassVar[int] = 0x02
    seq: int
    t_us: int
    accel_counts: Int3
    gyro_counts: Int3
    mag_counts: Int3


@dataclass(frozen=True, slots=True)
class Pressure:
    ID: ClassVar[int] = 0x03
    seq: int
    t_us: int
    pressure_counts: int


@dataclass(frozen=True, slots=True)
class Temperature:
    ID: ClassVar[int] = 0x04
    seq: int
    t_us: int
    temperature_counts: int


@dataclass(frozen=True, slots=True)
class Orientation:
    """An on-board orientation, (w, x, y, z), in the convention of `frame` (a FusionFrame value)."""

    ID: ClassVar[int] = 0x05
    seq: int
    t_us: int
    quat_wxyz: tuple[float, float, float, float]
    frame: int
    algorithm: int = 0


@dataclass(frozen=True, slots=True)
class Log:
    ID: ClassVar[int] = 0x0F
    level: int
    text: str


@dataclass(frozen=True, slots=True)
class Command:
    ID: ClassVar[int] = 0x10
    token: int
    op: int
    arg: int = 0


@dataclass(frozen=True, slots=True)
class CalWrite:
    """calibrated = matrix * (raw - offset); matrix is row-major 3x3 (9 floats)."""

    ID: ClassVar[int] = 0x11
    token: int
    sensor: int
    offset: Float3
    matrix: tuple[float, ...]
    magnitude: float


@dataclass(frozen=True, slots=True)
class Ack:
    ID: ClassVar[int] = 0x20
    token: int
    acked_id: int
    op: int
    status: int


@dataclass(frozen=True, slots=True)
class CalEcho:
    ID: ClassVar[int] = 0x21
    token: int
    sensor: int
    offset: Float3
    matrix: tuple[float, ...]
    magnitude: float
    flags: int = 0


Packet = Union[Hello, RawImu, Pressure, Temperature, Orientation, Log, Command, CalWrite, Ack, CalEcho]

PACKET_CLASSES: tuple[type, ...] = (Hello, RawImu, Pressure, Temperature, Orientation, Log, Command, CalWrite, Ack, CalEcho)
CLASSES_BY_ID: dict[int, type] = {cls.ID: cls for cls in PACKET_CLASSES}
