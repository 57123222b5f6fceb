"""The `hid` dialect: HID sensor input reports (usage page 0x20) to `Sample`s and events.

Two ways in:
- `feed_report(report, host_t_s)`: one input report as hidapi returns it (report ID byte first
  when the descriptor uses report IDs). `studio decode --dialect hid --hid-descriptor` uses this.
- `feed(chunk, host_t_s)`: the HID byte stream that `HidTransport` produces for sensor devices
  (and that recordings hold): frames of a u16 little-endian length and the bytes. A length with
  bit 15 set carries the report descriptor (the transport sends it first), so a recording is
  self-describing; any other frame is one input report. See docs/hid.md.

Mapping (board axes are the sensor's own HID axes):
- accelerometer -> `accel_g`, negated by default: Win8/HID accelerometers are gravity-positive
  (flat reads -1 g on z), a Sample is specific force (+1 g up at rest).
- gyrometer -> `gyro_dps`; compass flux -> `mag_ut` (a compass heading is a `heading` event);
- device orientation quaternion (0x0483) -> `quat_wxyz`, normalised, read in `quat_order`
  (default x, y, z, w: the order of the Windows sensor API's quaternion and of Linux IIO);
- inclinometer -> `angles` event (Win8: pitch about x, roll about y, yaw about z, compass = 360 - yaw);
- barometer -> `pressure_pa`; temperature sensor -> `temperature_c`;
- other sensors -> `hid_reading` events with their values by usage.
Each input report of a mapped sensor gives one Sample holding that sensor's fresh values and,
when `hold_latest`, the latest values of the other sensors (dropped once older than
`hold_max_age_s`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from firmware_protocol import hid_sensor as hs
from firmware_protocol.errors import DecodeError
from studio.dialects.base import BoardClock, DecodedItem
from studio.samples import BoardInfo, Event, Sample

QUAT_ORDERS = ("xyzw", "wxyz")


@dataclass(frozen=True, slots=True)
class HidDecoderParams:
    """How HID sensor readings become Samples."""

    quat_order: str = "xyzw"
    """Order of the four quaternion values in the report: "xyzw" (default; the Windows sensor API
    and Linux IIO order) or "wxyz". A wrong order shows as a pose that spins about the wrong axis."""
    accel_gravity_positive: bool = True
    """True (default): the device follows the Win8 convention (flat reads -1 g on z) and the decoder
    negates acceleration to specific force. False: the device already reports specific force."""
    hold_latest: bool = True
    """True (default): every Sample also carries the latest reading of the other sensors, so fusion
    sees accel, gyro and mag together. False: a Sample holds only the sensor that reported."""
    hold_max_age_s: float = 0.5
    """Seconds (stream time) a held reading stays usable. Raise it for slow sensors (a 1 Hz
    barometer); lower it to avoid stale magnetometer values after a sensor stops."""

    def __post_init__(self) -> None:
        if self.quat_order not in QUAT_ORDERS:
            raise ValueError(f"quat_order must be one of {', '.join(QUAT_ORDERS)}, not {self.quat_order!r}")
        if not self.hold_max_age_s >= 0:
            raise ValueError("hold_max_age_s must be >= 0")


def _vector(reading: hs.SensorReading, xyz: tuple[int, int, int], combined: int) -> list[hs.FieldValue] | None:
    """The three axis values: separate X/Y/Z usages, or one field of count 3 with the combined usage."""
    parts = [reading.get(u) for u in xyz]
    if all(p is not None for p in parts):
        return parts  # type: ignore[return-value]
    whole = reading.get(combined)
    if whole is not None and len(whole.raw) >= 3:
        return [hs.FieldValue(combined, (whole.raw[i],), (whole.scaled[i],), whole.unit, whole.unit_exponent)
                for i in range(3)]
    return None


class HidDecoder:
    """HID sensor reports in, Samples/events out. Never raises on bad bytes."""

    dialect = "hid"

    def __init__(
        self,
        descriptor: bytes | None = None,
        quat_order: str = "xyzw",
        accel_gravity_positive: bool = True,
        hold_latest: bool = True,
        hold_max_age_s: float = 0.5,
    ) -> None:
        self.params = HidDecoderParams(quat_order, accel_gravity_positive, hold_latest, hold_max_age_s)
        self._frames = hs.HidFrameParser()
        self.view: hs.DescriptorView | None = None
        self._announce: list[DecodedItem] = []
        self._held: dict[str, tuple[float | None, Any]] = {}
        self._clock: BoardClock | None = None
        self._ts_field: hs.HidField | None = None
        self._first_host_t_s: float | None = None
        self._unknown_unit_fields: set[tuple[int | None, int]] = set()
        self._stats: dict[str, int] = {
            "bytes": 0, "messages": 0, "errors": 0, "reports": 0, "descriptors": 0,
            "unknown_reports": 0, "truncated": 0, "garbage_bytes": 0, "unknown_units": 0, "degenerate": 0,
        }
        self.time_source = "host"
        if descriptor is not None:
            self._load(bytes(descriptor))

    # ------------------------------------------------------------------ descriptor
    def _load(self, descriptor: bytes) -> None:
        view = hs.parse_descriptor(descriptor)
        self.view = view
        self._held.clear()
        self._stats["descriptors"] += 1
        self._frames.expect_ids = frozenset(r for r in view.report_ids("input") if r is not None) \
            if view.uses_report_ids else None
        self._setup_time(view)
        sensors = tuple(s.kind if s.kind != "other" else hs.COLLECTION_NAMES.get(s.usage, f"0x{s.usage:02X}")
                        for s in view.sensors)
        self._announce = [BoardInfo(
            dialect="hid", name="HID sensor hub" if view.sensors else "HID device", frame="Win8",
            sensors=sensors,
            extra={"hid_time_source": self.time_source, "hid_quat_order": self.params.quat_order},
        )]
        self._announce.extend(view.errors)

    def _setup_time(self, view: hs.DescriptorView) -> None:
        """Board time only when every mapped sensor's input report carries the same kind of timestamp."""
        self._clock, self._ts_field, self.time_source = None, None, "host"
        mapped = [s for s in view.sensors if any(f.type == "input" for f in s.fields)]
        stamps = [s.field_for(hs.TIMESTAMP) for s in mapped]
        if not mapped or any(f is None for f in stamps):
            return
        first = stamps[0]
        assert first is not None
        if any((f.bit_size, f.unit, f.unit_exponent) != (first.bit_size, first.unit, first.unit_exponent)
               for f in stamps if f is not None):
            return
        tick_s, _ = hs.to_studio_units(hs.TIMESTAMP, first.unit, 10.0 ** first.unit_exponent)
        self._clock = BoardClock(tick_s=tick_s, wrap_bits=first.bit_size)
        self._ts_field = first
        self.time_source = "timestamp"

    # ------------------------------------------------------------------ feeding
    def feed(self, chunk: bytes, host_t_s: float | None = None) -> list[DecodedItem]:
        """Decodes the HID byte-stream framing (see the module docstring)."""
        self._stats["bytes"] += len(chunk)
        out: list[DecodedItem] = []
        before = self._frames.garbage_bytes
        for frame in self._frames.feed(bytes(chunk)):
            if isinstance(frame, DecodeError):
                self._stats["errors"] += 1
                out.append(frame)
                continue
            kind, data = frame
            if kind == "descriptor":
                self._load(data)
                out.extend(self._take_announce())
            else:
                out.extend(self._report(data, host_t_s))
        self._stats["garbage_bytes"] += self._frames.garbage_bytes - before
        return out

    def feed_report(self, report: bytes | DecodeError, host_t_s: float | None = None) -> list[DecodedItem]:
        """Decodes one input report. A DecodeError (a bad hex line) is counted and passed through."""
        if isinstance(report, DecodeError):
            self._stats["errors"] += 1
            return [report]
        self._stats["bytes"] += len(report)
        return self._report(bytes(report), host_t_s)

    def _take_announce(self) -> list[DecodedItem]:
        out, self._announce = self._announce, []
        self._stats["errors"] += sum(1 for i in out if isinstance(i, DecodeError))
        self._stats["messages"] += sum(1 for i in out if not isinstance(i, DecodeError))
        return out

    def _report(self, report: bytes, host_t_s: float | None) -> list[DecodedItem]:
        announce = self._take_announce()
        self._stats["reports"] += 1
        if self.view is None:
            self._stats["errors"] += 1
            return announce + [DecodeError("no_descriptor", "an input report arrived before any report descriptor")]
        readings = hs.decode_report(self.view, report)
        if isinstance(readings, DecodeError):
            self._stats["errors"] += 1
            if readings.code == "truncated":
                self._stats["truncated"] += 1
            elif readings.code == "unknown_report":
                self._stats["unknown_reports"] += 1
            return announce + [readings]
        t_s = self._time(readings, host_t_s)
        items: list[DecodedItem] = []
        for reading in readings:
            items.extend(self._map(reading, t_s, host_t_s))
        self._stats["messages"] += sum(1 for i in items if not isinstance(i, DecodeError))
        self._stats["errors"] += sum(1 for i in items if isinstance(i, DecodeError))
        return announce + items

    def _time(self, readings: list[hs.SensorReading], host_t_s: float | None) -> float | None:
        if self._clock is not None:
            for r in readings:
                v = r.get(hs.TIMESTAMP)
                if v is not None and v.raw:
                    return self._clock.unwrap(v.raw[0] & ((1 << self._ts_field.bit_size) - 1))  # type: ignore[union-attr]
            return None
        if host_t_s is None:
            return None
        if self._first_host_t_s is None:
            self._first_host_t_s = host_t_s
        return host_t_s - self._first_host_t_s

    # ------------------------------------------------------------------ mapping
    def _convert(self, reading: hs.SensorReading, value: hs.FieldValue, i: int) -> float | None:
        scaled = value.scaled[i]
        if scaled is None:
            return None
        result, known = hs.to_studio_units(value.usage, value.unit, scaled)
        if not known:
            key = (reading.report_id, value.usage)
            if key not in self._unknown_unit_fields:
                self._unknown_unit_fields.add(key)
                self._stats["unknown_units"] += 1
        return result

    def _vec(self, reading: hs.SensorReading, xyz: tuple[int, int, int], combined: int):
        parts = _vector(reading, xyz, combined)
        if parts is None:
            return None
        values = [self._convert(reading, p, 0) for p in parts]
        if any(v is None or not math.isfinite(v) for v in values):
            return None
        return (values[0], values[1], values[2])

    def _map(self, reading: hs.SensorReading, t_s: float | None, host_t_s: float | None) -> list[DecodedItem]:
        usage = reading.usage
        fresh: dict[str, Any] = {}
        events: list[DecodedItem] = []
        if usage in (0x73, 0x79):
            v = self._vec(reading, hs.ACCELERATION_XYZ, hs.ACCELERATION)
            if v is not None:
                fresh["accel_g"] = (0.0 - v[0], 0.0 - v[1], 0.0 - v[2]) if self.params.accel_gravity_positive else v
        elif usage in (0x76, 0x7A):
            v = self._vec(reading, hs.ANGULAR_VELOCITY_XYZ, hs.ANGULAR_VELOCITY)
            if v is not None:
                fresh["gyro_dps"] = v
        elif usage in (0x83, 0x8B):
            v = self._vec(reading, hs.MAGNETIC_FLUX_XYZ, hs.MAGNETIC_FLUX)
            if v is not None:
                fresh["mag_ut"] = v
            for hu, reference in hs.HEADINGS.items():
                h = reading.get(hu)
                if h is not None:
                    deg = self._convert(reading, h, 0)
                    if deg is not None:
                        events.append(Event("heading", t_s, {"compass_deg": deg % 360.0, "reference": reference}))
        elif usage in (0x86, 0x8C):
            v = self._vec(reading, hs.TILT_XYZ, hs.TILT)
            if v is not None:
                pitch, roll, yaw = v
                events.append(Event("angles", t_s, {
                    "roll_deg": roll, "pitch_deg": pitch, "yaw_deg": yaw,
                    "compass_deg": (360.0 - yaw) % 360.0, "frame": "Win8",
                }))
        elif usage == 0x8A:
            q = reading.get(hs.QUATERNION)
            if q is not None:
                quat = self._quat(q)
                if isinstance(quat, DecodeError):
                    events.append(quat)
                else:
                    fresh["quat_wxyz"] = quat
        elif usage == 0x31:
            p = reading.get(hs.ATMOSPHERIC_PRESSURE)
            if p is not None:
                pa = self._convert(reading, p, 0)
                if pa is not None and math.isfinite(pa):
                    fresh["pressure_pa"] = pa
        elif usage == 0x33:
            tc = reading.get(hs.TEMPERATURE)
            if tc is not None:
                c = self._convert(reading, tc, 0)
                if c is not None and math.isfinite(c):
                    fresh["temperature_c"] = c
        else:
            events.append(Event("hid_reading", t_s, {
                "sensor_usage": usage,
                "sensor": hs.COLLECTION_NAMES.get(usage, f"0x{usage:02X}"),
                "report_id": reading.report_id,
                "values": {f"0x{v.usage:04X}": [None if s is None else float(s) for s in v.scaled]
                           for v in reading.values},
            }))
        if fresh:
            events.insert(0, self._sample(fresh, t_s, host_t_s))
        return events

    def _quat(self, q: hs.FieldValue) -> tuple[float, float, float, float] | DecodeError:
        vals = q.scaled[:4]
        if len(vals) < 4 or any(v is None or not math.isfinite(v) for v in vals):
            self._stats["degenerate"] += 1
            return DecodeError("degenerate", "quaternion with missing or non-finite components")
        a, b, c, d = (float(v) for v in vals)  # type: ignore[arg-type]
        w, x, y, z = (d, a, b, c) if self.params.quat_order == "xyzw" else (a, b, c, d)
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if norm < 1e-6:
            self._stats["degenerate"] += 1
            return DecodeError("degenerate", "quaternion of zero length")
        return (w / norm, x / norm, y / norm, z / norm)

    def _sample(self, fresh: dict[str, Any], t_s: float | None, host_t_s: float | None) -> Sample:
        values = dict(fresh)
        if self.params.hold_latest:
            for name, (held_t, held_v) in list(self._held.items()):
                if name in values:
                    continue
                if t_s is not None and held_t is not None and t_s - held_t > self.params.hold_max_age_s:
                    del self._held[name]
                    continue
                values[name] = held_v
            for name, v in fresh.items():
                self._held[name] = (t_s, v)
        return Sample(t_s=t_s, host_t_s=host_t_s, **values)

    def stats(self) -> dict[str, Any]:
        out: dict[str, Any] = dict(self._stats)
        out["time_source"] = self.time_source
        return out


# ---------------------------------------------------------------------- text helpers for `studio decode`

def read_descriptor_file(path: str | Path) -> bytes:
    """A report descriptor from a file: raw binary, or hex text (0x.., commas, comments, C array).

    Raises ValueError with a one-line reason when the file is neither (the caller turns it into
    an exit-2 error); OSError when it cannot be read.
    """
    data = Path(path).read_bytes()
    if not data:
        raise ValueError(f"{path}: the file is empty")
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        return data
    if not text.strip() or not all(c.isprintable() or c in "\r\n\t" for c in text):
        return data
    parsed = hs.parse_hex_bytes(text)
    if isinstance(parsed, DecodeError):
        raise ValueError(f"{path}: not a binary descriptor and not hex text: {parsed.detail}")
    if not parsed:
        raise ValueError(f"{path}: no descriptor bytes in the file")
    return parsed


def parse_hex_reports(text: str) -> list[bytes | DecodeError]:
    """One input report per non-empty line of hex (spaces, commas and 0x optional; # comments).

    A line that is not hex becomes a DecodeError (code `syntax`, offset = line number) in its
    place, so the caller can print and count it; `HidDecoder.feed_report` accepts it as is.
    """
    out: list[bytes | DecodeError] = []
    for number, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].split("//", 1)[0].strip()
        if not body:
            continue
        try:
            out.append(b"".join(_hex_token(t) for t in body.replace(",", " ").split()))
        except ValueError:
            out.append(DecodeError("syntax", f"line {number} is not hex: {body[:40]!r}", number))
    return out


def _hex_token(token: str) -> bytes:
    """`0x5` / `0x05` is one byte; a bare token is hex pairs (`05`, `0520`)."""
    if token[:2].lower() == "0x":
        value = int(token[2:], 16)
        if not 0 <= value <= 0xFF:
            raise ValueError(token)
        return bytes([value])
    return bytes.fromhex(token)
