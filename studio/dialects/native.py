"""The native dialect in the device layer: native packets to Samples in physical units, BoardInfo and events.

Mapping (one item per packet, no buffering, so no added latency):
- `Hello` -> `BoardInfo(dialect="native", ...)` with the scales, axis maps and schema check in `extra`;
  emitted when it differs from the previous Hello (boards repeat it about once a second). Its scales and
  axis maps apply to every later packet.
- `RawImu` -> `Sample(t_s, seq, accel_g, gyro_dps, mag_ut)`: counts / counts-per-unit, remapped to the
  board's right-handed axes by the Hello axis maps; a sensor the Hello says is absent is None. Before any
  Hello, DEFAULT_SCALES and identity axes apply and the sample is counted in `samples_before_hello`.
- `Pressure` and `Temperature` sent just before the RawImu with the same `seq` (as the simulator and the
  README's firmware do) are merged into that RawImu's Sample, which keeps its own time: the IMU sample
  is never held back, and the result does not depend on how the stream is chunked. Any other Pressure or
  Temperature becomes a Sample of its own (`pressure_pa` or `temperature_c` only), emitted in arrival
  order when the next packet shows it has no RawImu partner (so a lone one waits for the next packet).
- `Orientation` -> its own `Sample(t_s, seq, quat_wxyz=...)`, normalised.
- `Log` -> `Event("log", {level, text})`, `Ack` -> `Event("ack", {...})`, `CalEcho` -> `Event("cal_echo", {...})`.
- `t_s` is the board's `t_us` unwrapped across its 32-bit wrap (`BoardClock(1e-6, 32)`), from the first
  timestamped packet; gaps in `RawImu.seq` are counted (`SeqCounter(16)`).
Host-bound packets (Command, CalWrite) seen on the board's stream are counted in `host_packets` and skipped.

`encode_command()` and `encode_cal_write()` build the bytes the studio sends to a board.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from firmware_protocol.errors import DecodeError
from firmware_protocol.native import codec, spec
from firmware_protocol.native.packets import (
    Ack,
    CalEcho,
    CalWrite,
    Command,
    Hello,
    Log,
    Orientation,
    Pressure,
    RawImu,
    Temperature,
)
from firmware_protocol.native.parser import NativeParser
from studio.dialects.base import BoardClock, DecodedItem, SeqCounter
from studio.samples import BoardInfo, Event, Sample


@dataclass(frozen=True, slots=True)
class NativeScales:
    """Counts per unit used to turn native counts into physical units."""

    accel_counts_per_g: float = 8192.0
    """FXOS8700 at +-4 g."""
    gyro_counts_per_dps: float = 16.0
    """FXAS21002 at +-2000 deg/s."""
    mag_counts_per_ut: float = 10.0
    """FXOS8700 magnetometer (0.1 uT per count)."""
    pressure_counts_per_pa: float = 4.0
    """MPL3115 (Q18.2 pascal)."""
    temperature_counts_per_c: float = 256.0
    temperature_offset_c: float = 0.0


DEFAULT_SCALES = NativeScales()
"""The scales assumed before a Hello arrives (they equal the simulator's SensorScales defaults)."""

IDENTITY_AXES = (1, 2, 3)
_FRAMES = {1: "NED", 2: "Android", 3: "Win8"}
_SENSOR_NAMES = ((0x01, "accel"), (0x02, "gyro"), (0x04, "mag"), (0x08, "pressure"), (0x10, "temperature"), (0x20, "orientation"))
_ALL_SENSORS = 0x3F
_CAL_UNITS = {0: "uT", 1: "g", 2: "dps"}


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", float(x)))[0]


def axis_map_valid(axes: Sequence[int]) -> bool:
    """True when `axes` (Hello axis codes) picks each sent axis exactly once, with a sign."""
    return len(axes) == 3 and sorted(abs(a) for a in axes) == [1, 2, 3]


def _mapper(axes: Sequence[int], counts_per_unit: float) -> tuple[int, float, int, float, int, float]:
    """(i0, k0, i1, k1, i2, k2): board axis j = counts[i_j] / k_j.

    Dividing (rather than multiplying by 1/scale) gives exactly counts / scale, bit for bit.
    """
    out: list[Any] = []
    for a in axes:
        out += [abs(a) - 1, math.copysign(counts_per_unit, a)]
    return tuple(out)  # type: ignore[return-value]


def _scale_ok(x: float) -> bool:
    return math.isfinite(x) and x > 0.0


class NativeDecoder:
    """Raw chunks of the native protocol in; Samples, BoardInfo, Events and DecodeErrors out."""

    dialect = "native"

    def __init__(self) -> None:
        self.parser = NativeParser()
        self.clock = BoardClock(1e-6, 32)
        self.seq = SeqCounter(16)
        self.scales = DEFAULT_SCALES
        self.sensors = _ALL_SENSORS
        self.board_info: BoardInfo | None = None
        """The latest BoardInfo (None until a Hello arrived)."""
        self.hello: Hello | None = None
        self._accel = _mapper(IDENTITY_AXES, DEFAULT_SCALES.accel_counts_per_g)
        self._gyro = _mapper(IDENTITY_AXES, DEFAULT_SCALES.gyro_counts_per_dps)
        self._mag = _mapper(IDENTITY_AXES, DEFAULT_SCALES.mag_counts_per_ut)
        self._counts = {
            "samples": 0, "samples_before_hello": 0, "hellos": 0, "host_packets": 0, "value_errors": 0, "merged": 0,
        }
        self._env: dict[str, Any] | None = None
        """Pressure/Temperature waiting for the RawImu of their seq: seq, t_s, host_t_s, pressure_pa, temperature_c."""

    # The studio's side of the conversation: bytes to send to the board.
    @staticmethod
    def encode_command(op: str | int, arg: int = 0, token: int = 0) -> bytes:
        return encode_command(op, arg, token)

    @staticmethod
    def encode_cal_write(
        sensor: str | int, offset: Sequence[float], matrix: Sequence[Any], magnitude: float = 0.0, token: int = 0
    ) -> bytes:
        return encode_cal_write(sensor, offset, matrix, magnitude, token)

    def feed(self, chunk: bytes, host_t_s: float | None = None) -> list[DecodedItem]:
        """Decode what `chunk` completes; samples are stamped with `host_t_s`."""
        out: list[DecodedItem] = []
        counts = self._counts
        for item in self.parser.feed(chunk):
            cls = item.__class__
            if cls is RawImu:
                counts["samples"] += 1
                if self.hello is None:
                    counts["samples_before_hello"] += 1
                self.seq.update(item.seq)
                sample = self._sample(item, host_t_s)
                env = self._env
                if env is not None:
                    self._env = None
                    if env["seq"] == item.seq:
                        counts["merged"] += 1
                        sample = Sample(
                            sample.t_s, sample.seq, sample.accel_g, sample.gyro_dps, sample.mag_ut,
                            env["pressure_pa"], env["temperature_c"], host_t_s=host_t_s,
                        )
                    else:
                        out.append(_env_sample(env))
                out.append(sample)
                continue
            if cls is Pressure or cls is Temperature:
                self._on_env(item, host_t_s, out)
                continue
            if self._env is not None:
                out.append(_env_sample(self._env))
                self._env = None
            if cls is DecodeError:
                out.append(item)
            elif cls is Hello:
                out.extend(self._on_hello(item))
            elif cls is Orientation:
                out.append(self._orientation(item, host_t_s))
            elif cls is Log:
                level = spec.enum_name("LogLevel", item.level)
                out.append(Event("log", fields={"level": (level or str(item.level)).lower(), "text": item.text}))
            elif cls is Ack:
                out.append(_ack_event(item))
            elif cls is CalEcho:
                out.append(_cal_echo_event(item))
            else:
                counts["host_packets"] += 1
        return out

    def _on_env(self, p: Pressure | Temperature, host_t_s: float | None, out: list[DecodedItem]) -> None:
        s = self.scales
        if p.__class__ is Pressure:
            key, value = "pressure_pa", p.pressure_counts / s.pressure_counts_per_pa
        else:
            key, value = "temperature_c", p.temperature_counts / s.temperature_counts_per_c + s.temperature_offset_c
        t_s = self.clock.unwrap(p.t_us)
        env = self._env
        if env is not None and (env["seq"] != p.seq or env[key] is not None):
            out.append(_env_sample(env))
            env = None
        if env is None:
            env = {"seq": p.seq, "t_s": t_s, "host_t_s": host_t_s, "pressure_pa": None, "temperature_c": None}
        env[key] = value
        self._env = env

    def _sample(self, p: RawImu, host_t_s: float | None) -> Sample:
        a, g, m = p.accel_counts, p.gyro_counts, p.mag_counts
        s = self.sensors
        A, G, M = self._accel, self._gyro, self._mag
        return Sample(
            self.clock.unwrap(p.t_us),
            p.seq,
            (a[A[0]] / A[1], a[A[2]] / A[3], a[A[4]] / A[5]) if s & 0x01 else None,
            (g[G[0]] / G[1], g[G[2]] / G[3], g[G[4]] / G[5]) if s & 0x02 else None,
            (m[M[0]] / M[1], m[M[2]] / M[3], m[M[4]] / M[5]) if s & 0x04 else None,
            host_t_s=host_t_s,
        )

    def _orientation(self, p: Orientation, host_t_s: float | None) -> Sample | DecodeError:
        q = p.quat_wxyz
        norm = math.sqrt(sum(c * c for c in q)) if all(math.isfinite(c) for c in q) else float("nan")
        t_s = self.clock.unwrap(p.t_us)
        if not norm > 1e-6:
            self._counts["value_errors"] += 1
            return DecodeError("value", f"Orientation quaternion {q} cannot be normalised")
        return Sample(t_s, p.seq, quat_wxyz=tuple(c / norm for c in q), host_t_s=host_t_s)  # type: ignore[arg-type]

    def _on_hello(self, h: Hello) -> list[DecodedItem]:
        self._counts["hellos"] += 1
        if h == self.hello:
            return []
        out: list[DecodedItem] = []
        defaults = DEFAULT_SCALES
        values = {}
        for name in NativeScales.__dataclass_fields__:
            v = getattr(h, name)
            if name == "temperature_offset_c":
                ok = math.isfinite(v)
            else:
                ok = _scale_ok(v)
            if not ok:
                out.append(self._value_error(f"Hello {name} = {v} is not usable; keeping {getattr(defaults, name)}"))
                v = getattr(defaults, name)
            values[name] = v
        self.scales = NativeScales(**values)
        maps = {}
        for name in ("accel_axes", "gyro_axes", "mag_axes"):
            axes = getattr(h, name)
            if not axis_map_valid(axes):
                out.append(self._value_error(f"Hello {name} = {list(axes)} is not an axis map; using identity"))
                axes = IDENTITY_AXES
            maps[name] = tuple(axes)
        self._accel = _mapper(maps["accel_axes"], self.scales.accel_counts_per_g)
        self._gyro = _mapper(maps["gyro_axes"], self.scales.gyro_counts_per_dps)
        self._mag = _mapper(maps["mag_axes"], self.scales.mag_counts_per_ut)
        self.sensors = h.sensors
        self.hello = h
        if h.protocol_version <= spec.PROTOCOL_VERSION:
            compatible: bool | None = h.schema_hash == spec.schema_hash(h.protocol_version)
        else:
            compatible = None
        extra: dict[str, Any] = {f: getattr(self.scales, f) for f in NativeScales.__dataclass_fields__}
        extra.update({k: list(v) for k, v in maps.items()})
        extra.update(
            {
                "protocol_version": h.protocol_version,
                "schema_hash": h.schema_hash,
                "schema_compatible": compatible,
            }
        )
        rate = h.sample_rate_hz if _scale_ok(h.sample_rate_hz) else None
        self.board_info = BoardInfo(
            dialect="native",
            name=h.board_name,
            board_id=h.board_id,
            firmware=h.firmware_version,
            rate_hz=rate,
            frame=_FRAMES.get(h.fusion_frame),
            sensors=tuple(name for bit, name in _SENSOR_NAMES if h.sensors & bit),
            extra=extra,
        )
        out.insert(0, self.board_info)
        return out

    def _value_error(self, detail: str) -> DecodeError:
        self._counts["value_errors"] += 1
        return DecodeError("value", detail)

    def stats(self) -> dict[str, Any]:
        """bytes, messages, errors, frames, crc_errors, oversize, cobs_errors, resyncs, seq_gaps, unknown_ids, ...

        `errors` counts every DecodeError returned (framing, decoding and unusable values).
        """
        out: dict[str, Any] = {"dialect": self.dialect}
        out.update(self.parser.stats())
        out["errors"] += self._counts["value_errors"]
        out["seq_gaps"] = self.seq.seq_gaps
        out["seq_gap_events"] = self.seq.gap_events
        out["clock_wraps"] = self.clock.wraps
        out["clock_backwards"] = self.clock.backwards
        out.update(self._counts)
        return out


def _env_sample(env: dict[str, Any]) -> Sample:
    return Sample(
        env["t_s"], env["seq"], pressure_pa=env["pressure_pa"], temperature_c=env["temperature_c"], host_t_s=env["host_t_s"]
    )


def _ack_event(a: Ack) -> Event:
    acked = spec.PACKETS_BY_ID.get(a.acked_id)
    status = spec.enum_name("AckStatus", a.status)
    return Event(
        "ack",
        fields={
            "token": a.token,
            "acked": acked.name if acked else f"0x{a.acked_id:02X}",
            "op": (spec.enum_name("CommandOp", a.op) or a.op) if a.acked_id == Command.ID else None,
            "status": status or a.status,
            "ok": a.status == 0,
        },
    )


def _cal_echo_event(e: CalEcho) -> Event:
    m = e.matrix
    return Event(
        "cal_echo",
        fields={
            "token": e.token,
            "sensor": (spec.enum_name("CalSensor", e.sensor) or str(e.sensor)).lower(),
            "unit": _CAL_UNITS.get(e.sensor),
            "offset": list(e.offset),
            "matrix": [list(m[0:3]), list(m[3:6]), list(m[6:9])],
            "magnitude": e.magnitude,
            "persistent": bool(e.flags & 0x01),
            "active": bool(e.flags & 0x02),
        },
    )


def _enum_arg(enum: str, value: str | int) -> int:
    if isinstance(value, str):
        return spec.enum_value(enum, value)
    if spec.enum_name(enum, value) is None:
        raise ValueError(f"{value} is not a {enum} value")
    return int(value)


def encode_command(op: str | int, arg: int = 0, token: int = 0) -> bytes:
    """The frame of Command(op, arg); `op` is a CommandOp name ("SEND_HELLO", "get_cal"...) or value.

    For GET_CAL and CLEAR_CAL, `arg` may also be a CalSensor name ("mag"). Raises ValueError on bad input.
    """
    op_value = _enum_arg("CommandOp", op)
    if isinstance(arg, str):
        arg = spec.enum_value("CalSensor", arg)
    return codec.encode(Command(token, op_value, int(arg)))


def _flat_matrix(matrix: Sequence[Any]) -> tuple[float, ...]:
    flat = [float(v) for row in matrix for v in row] if len(matrix) == 3 else [float(v) for v in matrix]
    if len(flat) != 9:
        raise ValueError("matrix must be 3x3 (nested) or 9 values (row-major)")
    return tuple(flat)


def encode_cal_write(
    sensor: str | int, offset: Sequence[float], matrix: Sequence[Any], magnitude: float = 0.0, token: int = 0
) -> bytes:
    """The frame of a CalWrite: calibrated = matrix * (raw - offset).

    `sensor` is "mag" (offset = hard iron in uT, matrix = inverse soft iron), "accel" (g) or "gyro" (dps);
    `matrix` is 3x3 nested or 9 row-major values. Values must be finite (ValueError otherwise).
    """
    values = [float(v) for v in offset] + list(_flat_matrix(matrix)) + [float(magnitude)]
    if len(values) != 13 or not all(math.isfinite(v) for v in values):
        raise ValueError("calibration values must be 3 offsets, a 3x3 matrix and a magnitude, all finite")
    packet = CalWrite(token, _enum_arg("CalSensor", sensor), tuple(values[0:3]), tuple(values[3:12]), values[12])
    return codec.encode(packet)


def cal_echo_matches(
    echo: Event | Mapping[str, Any], offset: Sequence[float], matrix: Sequence[Any], magnitude: float = 0.0
) -> bool:
    """True when a cal_echo event carries exactly these values, to binary32 precision (confirm by echo)."""
    fields = echo.fields if isinstance(echo, Event) else echo
    sent = [_f32(v) for v in offset] + [_f32(v) for v in _flat_matrix(matrix)] + [_f32(magnitude)]
    got = list(fields["offset"]) + [v for row in fields["matrix"] for v in row] + [fields["magnitude"]]
    return len(got) == len(sent) and all(a == b for a, b in zip(got, sent))
