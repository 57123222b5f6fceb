"""HID report descriptors and HID sensor (usage page 0x20) reports: parse, decode, build feature reports.

Pure and stdlib-only. Nothing here raises on bad bytes:
- `parse_descriptor(desc)` returns a `DescriptorView` whose `errors` list what was wrong;
  whatever could be parsed before (and around) the damage is still there.
- `decode_report(view, report)` returns `SensorReading`s or one `DecodeError`.
- `build_feature_report(...)` returns the bytes to send or a `DecodeError`.

Conventions (the HID 1.11 spec, the HID Sensor Usages tables, and what Linux and Windows do):
- A field's `bit_offset` counts from the first bit after the report ID byte (when the descriptor
  uses report IDs); bits are little-endian, LSB first, as HID packs them.
- Logical Minimum is always read as signed. Logical Maximum is read as signed only when the
  minimum is negative (as Linux does), so `15 00 26 FF FF` is 0..65535.
- A field is signed when its logical minimum is negative.
- Unit Exponent: the 4-bit nibble form sensor descriptors use (0x0E = 10^-2) for values below 16,
  otherwise the item's signed value.
- The scaled value of a field is `raw * 10**unit_exponent`. Physical Minimum/Maximum are ignored,
  as the HID sensor spec says and Linux does.
- Units follow the de facto sensor meanings of the Microsoft `HidSensorSpec.h` macros, which the
  Linux driver also uses (so `66 11 E0` is m/s^2 even though a literal reading of the HID Unit
  nibbles would give cm/s^2; `66 F1 E1` is Pa; `67 01 E1 F0 00` is gauss). With no Unit item the
  HID sensor defaults apply (acceleration g, angular velocity deg/s, flux milligauss, angles
  degrees, pressure bar, timestamp s, report interval ms).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Mapping

from firmware_protocol.errors import DecodeError

SENSOR_PAGE = 0x20

SENSOR_KINDS: dict[int, str] = {
    0x73: "accelerometer", 0x79: "accelerometer",
    0x76: "gyrometer", 0x7A: "gyrometer",
    0x83: "compass", 0x8B: "compass",
    0x86: "inclinometer", 0x8C: "inclinometer",
    0x8A: "orientation",
    0x31: "barometer",
}
"""Sensor collection usage (page 0x20) -> the `kind` of the `studio hid-describe` contract."""

# Data-field usages (page 0x20, 16-bit ids).
ACCELERATION = 0x0452
ACCELERATION_XYZ = (0x0453, 0x0454, 0x0455)
ANGULAR_VELOCITY = 0x0456
ANGULAR_VELOCITY_XYZ = (0x0457, 0x0458, 0x0459)
TILT = 0x047E
TILT_XYZ = (0x047F, 0x0480, 0x0481)
ROTATION_MATRIX = 0x0482
QUATERNION = 0x0483
MAGNETIC_FLUX = 0x0484
MAGNETIC_FLUX_XYZ = (0x0485, 0x0486, 0x0487)
HEADINGS: dict[int, str] = {
    0x0471: "magnetic",
    0x0475: "compensated_magnetic",
    0x0476: "compensated_true",
    0x0477: "magnetic",
    0x0478: "true",
}
ATMOSPHERIC_PRESSURE = 0x0431
TEMPERATURE = 0x0434
TIMESTAMP = 0x0529
SENSOR_STATE = 0x0201
SENSOR_EVENT = 0x0202
REPORT_INTERVAL = 0x030E
REPORTING_STATE = 0x0316
POWER_STATE = 0x0319
REPORTING_ALL_EVENTS = 0x0841
POWER_D0_FULL = 0x0851

MAX_REPORT_BITS_PER_FIELD = 256
"""Report Size above this is rejected (Linux's limit too): no sensor value is wider."""
MAX_REPORT_COUNT = 4096
MAX_USAGE_RANGE = 4096
MAX_PUSH_DEPTH = 32
MAX_FRAME_BYTES = 4096
"""Largest report or descriptor carried by one frame of the HID byte-stream framing."""

UNIT_NONE = 0
UNIT_M_PER_S2 = 0xE011
UNIT_G_DEPRECATED = 0x1A
UNIT_DEG_PER_S = 0xF014
UNIT_DEG_PER_S_DEPRECATED = 0x15
UNIT_RAD_PER_S = 0xF012
UNIT_DEGREES = 0x14
UNIT_RADIANS = 0x12
UNIT_GAUSS = 0x00F0E101
UNIT_MILLIGAUSS_DEPRECATED = 0x1C
UNIT_PASCAL = 0xE1F1
UNIT_KELVIN = 0x00010001
UNIT_FAHRENHEIT = 0x00010003
UNIT_SECOND = 0x1001
UNIT_MILLISECOND_DEPRECATED = 0x19
UNIT_LUX = 0x010000E1

_G0_M_PER_S2 = 9.80665
_RAD_TO_DEG = 180.0 / math.pi

# quantity -> {unit value: (scale, offset)} taking the scaled field value to the studio unit;
# the UNIT_NONE entry is the HID sensor default for that quantity.
_CONVERSIONS: dict[str, dict[int, tuple[float, float]]] = {
    "accel_g": {UNIT_NONE: (1.0, 0.0), UNIT_G_DEPRECATED: (1.0, 0.0), UNIT_M_PER_S2: (1.0 / _G0_M_PER_S2, 0.0)},
    "gyro_dps": {UNIT_NONE: (1.0, 0.0), UNIT_DEG_PER_S: (1.0, 0.0), UNIT_DEG_PER_S_DEPRECATED: (1.0, 0.0),
                 UNIT_RAD_PER_S: (_RAD_TO_DEG, 0.0)},
    "mag_ut": {UNIT_NONE: (0.1, 0.0), UNIT_MILLIGAUSS_DEPRECATED: (0.1, 0.0), UNIT_GAUSS: (100.0, 0.0)},
    "angle_deg": {UNIT_NONE: (1.0, 0.0), UNIT_DEGREES: (1.0, 0.0), UNIT_RADIANS: (_RAD_TO_DEG, 0.0)},
    "pressure_pa": {UNIT_NONE: (1e5, 0.0), UNIT_PASCAL: (1.0, 0.0)},
    "temperature_c": {UNIT_NONE: (1.0, 0.0), UNIT_KELVIN: (1.0, -273.15), UNIT_FAHRENHEIT: (5.0 / 9.0, -160.0 / 9.0)},
    "time_s": {UNIT_NONE: (1.0, 0.0), UNIT_SECOND: (1.0, 0.0), UNIT_MILLISECOND_DEPRECATED: (1e-3, 0.0)},
    "interval_ms": {UNIT_NONE: (1.0, 0.0), UNIT_SECOND: (1e3, 0.0), UNIT_MILLISECOND_DEPRECATED: (1.0, 0.0)},
    "unitless": {},
}

USAGE_NAMES: dict[int, str] = {
    0x0201: "sensor state", 0x0202: "sensor event",
    0x0301: "friendly name", 0x0302: "persistent unique id", 0x0303: "sensor status",
    0x0304: "minimum report interval", 0x0305: "manufacturer", 0x0306: "model", 0x0307: "serial number",
    0x0308: "description", 0x0309: "connection type", 0x030E: "report interval",
    0x030F: "change sensitivity abs", 0x0312: "accuracy", 0x0313: "resolution", 0x0314: "range maximum",
    0x0315: "range minimum", 0x0316: "reporting state", 0x0319: "power state",
    0x0431: "atmospheric pressure", 0x0432: "reference pressure", 0x0433: "relative humidity",
    0x0434: "temperature",
    0x0450: "motion", 0x0451: "motion state", 0x0452: "acceleration", 0x0453: "acceleration x",
    0x0454: "acceleration y", 0x0455: "acceleration z", 0x0456: "angular velocity",
    0x0457: "angular velocity x", 0x0458: "angular velocity y", 0x0459: "angular velocity z",
    0x0470: "orientation", 0x0471: "magnetic heading", 0x0472: "heading x", 0x0473: "heading y",
    0x0474: "heading z", 0x0475: "compensated magnetic north", 0x0476: "compensated true north",
    0x0477: "magnetic north", 0x0478: "true north", 0x047E: "tilt", 0x047F: "tilt x", 0x0480: "tilt y",
    0x0481: "tilt z", 0x0482: "rotation matrix", 0x0483: "quaternion", 0x0484: "magnetic flux",
    0x0485: "magnetic flux x", 0x0486: "magnetic flux y", 0x0487: "magnetic flux z",
    0x0488: "magnetometer accuracy", 0x04D1: "illuminance", 0x04D2: "color temperature",
    0x04D4: "chromaticity x", 0x04D5: "chromaticity y", 0x0529: "timestamp",
}
_MODIFIER_NAMES = {
    0x1: "change sensitivity abs", 0x2: "max", 0x3: "min", 0x4: "accuracy", 0x5: "resolution",
    0x6: "threshold high", 0x7: "threshold low", 0x8: "calibration offset", 0x9: "calibration multiplier",
    0xA: "report interval", 0xB: "frequency max", 0xC: "period max", 0xD: "change sensitivity range %",
    0xE: "change sensitivity relative %", 0xF: "vendor",
}
COLLECTION_NAMES: dict[int, str] = {
    0x01: "sensor collection", 0x11: "biometric presence", 0x31: "barometer", 0x32: "humidity",
    0x33: "temperature", 0x41: "ambient light", 0x73: "accelerometer 3D", 0x76: "gyrometer 3D",
    0x79: "generic accelerometer", 0x7A: "generic gyrometer", 0x7B: "gravity vector",
    0x83: "compass 3D", 0x86: "inclinometer 3D", 0x8A: "device orientation", 0x8B: "generic compass",
    0x8C: "generic inclinometer", 0x8E: "relative orientation", 0xC1: "geomagnetic orientation",
    0xE1: "custom", 0xE2: "generic",
}

_COLLECTION_TYPES = {0: "physical", 1: "application", 2: "logical", 3: "report", 4: "named array",
                     5: "usage switch", 6: "usage modifier"}
_MAIN_TYPES = {0x8: "input", 0x9: "output", 0xB: "feature"}


def usage_name(usage: int, usage_page: int = SENSOR_PAGE) -> str:
    """A short name for people: 'acceleration x', 'acceleration [max]', or the hex id when unknown."""
    if usage_page != SENSOR_PAGE:
        return "vendor" if usage_page >= 0xFF00 else f"page 0x{usage_page:04X}"
    if usage == 0:
        return "padding"
    if usage in USAGE_NAMES:
        return USAGE_NAMES[usage]
    base, modifier = usage & 0x0FFF, usage >> 12
    if base in USAGE_NAMES and modifier in _MODIFIER_NAMES:
        return f"{USAGE_NAMES[base]} [{_MODIFIER_NAMES[modifier]}]"
    return f"0x{usage:04X}"


@dataclass(frozen=True, slots=True)
class HidField:
    """One run of values of a main item that share a usage (or one array, or one padding run)."""

    type: str
    """input, output or feature."""
    report_id: int | None
    usage_page: int
    usage: int
    """The 16-bit usage id; 0 for constant padding. For arrays, the enclosing logical collection's usage."""
    bit_offset: int
    """First bit of the first value, counted after the report ID byte."""
    bit_size: int
    count: int
    logical_min: int
    logical_max: int
    unit: int
    """The Unit item's value (0 when none)."""
    unit_exponent: int
    """Signed power of ten applied to the raw value."""
    flags: int
    """The main item's data bits (bit 0 constant, bit 1 variable, bit 6 null state...)."""
    selectors: tuple[int, ...] = ()
    """Array fields: the selector usages a value picks from (value = logical_min + index)."""
    sensor_index: int | None = None
    """Index into `DescriptorView.sensors` of the sensor collection holding this field."""

    @property
    def is_constant(self) -> bool:
        return bool(self.flags & 0x01)

    @property
    def is_array(self) -> bool:
        return not self.flags & 0x02 and not (self.is_constant and self.usage == 0)

    @property
    def is_padding(self) -> bool:
        return self.is_constant and self.usage == 0 and not self.selectors

    @property
    def is_signed(self) -> bool:
        return self.logical_min < 0

    @property
    def has_null_state(self) -> bool:
        return bool(self.flags & 0x40)

    def to_json(self) -> dict[str, Any]:
        """The field object of the `studio hid-describe --json` contract (plus name/report_id extras)."""
        out: dict[str, Any] = {
            "type": self.type,
            "usage_page": self.usage_page,
            "usage": self.usage,
            "bit_offset": self.bit_offset,
            "bit_size": self.bit_size,
            "count": self.count,
            "logical_min": self.logical_min,
            "logical_max": self.logical_max,
            "unit": self.unit,
            "unit_exponent": self.unit_exponent,
            "name": usage_name(self.usage, self.usage_page),
            "report_id": self.report_id,
        }
        if self.selectors:
            out["selectors"] = list(self.selectors)
        return out


@dataclass(frozen=True, slots=True)
class HidSensor:
    """One sensor collection (usage page 0x20, usage 0x02..0xFF except the hub's 0x01)."""

    kind: str
    usage: int
    report_id: int | None
    """The report ID of its input fields (of its first field when it has no inputs); None without IDs."""
    fields: tuple[HidField, ...]
    index: int

    @property
    def name(self) -> str:
        return COLLECTION_NAMES.get(self.usage, f"sensor 0x{self.usage:02X}")

    def field_for(self, usage: int, type_: str = "input") -> HidField | None:
        for f in self.fields:
            if f.usage == usage and f.type == type_:
                return f
        return None

    def to_json(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "usage": self.usage,
            "report_id": self.report_id,
            "name": self.name,
            "fields": [f.to_json() for f in self.fields],
        }


@dataclass(frozen=True, slots=True)
class DescriptorView:
    """The parsed report descriptor: fields, sensors, report sizes and what went wrong."""

    fields: tuple[HidField, ...]
    sensors: tuple[HidSensor, ...]
    uses_report_ids: bool
    report_bits: Mapping[tuple[str, int | None], int]
    """(type, report_id) -> bits after the report ID byte."""
    errors: tuple[DecodeError, ...] = ()
    warnings: tuple[str, ...] = ()
    top_usage_page: int | None = None
    top_usage: int | None = None
    """Usage page and usage of the first top-level collection (tells sensor from vendor devices)."""
    descriptor_bytes: int = 0

    def report_bytes(self, type_: str, report_id: int | None) -> int:
        """Length of that report in bytes, not counting the report ID byte (0 when no such report)."""
        return (self.report_bits.get((type_, report_id), 0) + 7) // 8

    def report_ids(self, type_: str) -> tuple[int | None, ...]:
        return tuple(sorted((rid for (t, rid) in self.report_bits if t == type_), key=lambda r: -1 if r is None else r))

    @property
    def is_sensor_device(self) -> bool:
        return bool(self.sensors) or self.top_usage_page == SENSOR_PAGE

    def to_json(self) -> dict[str, Any]:
        """The `studio hid-describe --json` object; `errors`/`warnings` extend the contract."""
        return {
            "sensors": [s.to_json() for s in self.sensors],
            "errors": [e.to_json() for e in self.errors],
            "warnings": list(self.warnings),
        }


# --------------------------------------------------------------------------------------- parser

@dataclass(slots=True)
class _Globals:
    usage_page: int = 0
    logical_min: int = 0
    logical_max_u: int = 0
    logical_max_s: int = 0
    unit_exponent: int = 0
    unit: int = 0
    report_size: int = 0
    report_id: int | None = None
    report_count: int = 0

    def copy(self) -> "_Globals":
        return _Globals(self.usage_page, self.logical_min, self.logical_max_u, self.logical_max_s,
                        self.unit_exponent, self.unit, self.report_size, self.report_id, self.report_count)


@dataclass(slots=True)
class _Collection:
    ctype: int
    usage_page: int
    usage: int
    sensor_index: int | None


@dataclass(slots=True)
class _SensorBuilder:
    usage: int
    fields: list[HidField] = field(default_factory=list)


def _signed(value: int, nbits: int) -> int:
    if nbits and value & (1 << (nbits - 1)):
        return value - (1 << nbits)
    return value


def parse_descriptor(desc: bytes) -> DescriptorView:
    """Parses a HID report descriptor; never raises. Damage is listed in `errors`."""
    desc = bytes(desc)
    errors: list[DecodeError] = []
    warnings: list[str] = []
    g = _Globals()
    stack: list[_Globals] = []
    usages: list[tuple[int | None, int]] = []  # (page or None to resolve at the main item, id)
    usage_min: tuple[int | None, int] | None = None
    collections: list[_Collection] = []
    sensors: list[_SensorBuilder] = []
    fields: list[HidField] = []
    offsets: dict[tuple[str, int | None], int] = {}
    uses_ids = False
    fields_before_ids = False
    top: tuple[int, int] | None = None
    pos = 0
    n = len(desc)

    def err(code: str, detail: str, at: int) -> None:
        errors.append(DecodeError(code, detail, at))

    while pos < n:
        start = pos
        prefix = desc[pos]
        if prefix == 0xFE:  # long item: bDataSize, bLongItemTag, data
            if pos + 3 > n or pos + 3 + desc[pos + 1] > n:
                err("truncated", f"long item at byte {pos} runs past the end of the descriptor", pos)
                break
            warnings.append(f"long item (tag 0x{desc[pos + 2]:02X}) at byte {pos} skipped")
            pos += 3 + desc[pos + 1]
            continue
        size = (0, 1, 2, 4)[prefix & 0x03]
        itype = (prefix >> 2) & 0x03
        tag = prefix >> 4
        if pos + 1 + size > n:
            err("truncated", f"item 0x{prefix:02X} at byte {pos} needs {size} data bytes, "
                             f"only {n - pos - 1} left", pos)
            break
        data = desc[pos + 1:pos + 1 + size]
        pos += 1 + size
        uval = int.from_bytes(data, "little")
        sval = _signed(uval, 8 * size)

        if itype == 1:  # global
            if tag == 0x0:
                g.usage_page = uval & 0xFFFF
            elif tag == 0x1:
                g.logical_min = sval
            elif tag == 0x2:
                g.logical_max_u, g.logical_max_s = uval, sval
            elif tag in (0x3, 0x4):
                pass  # physical min/max: the HID sensor spec scales by the unit exponent only
            elif tag == 0x5:
                g.unit_exponent = _signed(uval, 4) if uval < 16 else sval
            elif tag == 0x6:
                g.unit = uval
            elif tag == 0x7:
                if not 0 < uval <= MAX_REPORT_BITS_PER_FIELD:
                    err("bad_report_size", f"Report Size {uval} at byte {start} is outside "
                                           f"1..{MAX_REPORT_BITS_PER_FIELD}", start)
                    g.report_size = 0
                else:
                    g.report_size = uval
            elif tag == 0x8:
                if not 1 <= uval <= 255:
                    err("bad_report_id", f"Report ID {uval} at byte {start} is outside 1..255", start)
                else:
                    if not uses_ids and fields:
                        fields_before_ids = True
                    uses_ids = True
                    g.report_id = uval
            elif tag == 0x9:
                if uval > MAX_REPORT_COUNT:
                    err("bad_report_count", f"Report Count {uval} at byte {start} exceeds {MAX_REPORT_COUNT}", start)
                    g.report_count = 0
                else:
                    g.report_count = uval
            elif tag == 0xA:
                if len(stack) >= MAX_PUSH_DEPTH:
                    err("push_overflow", f"Push at byte {start} nests deeper than {MAX_PUSH_DEPTH}", start)
                else:
                    stack.append(g.copy())
            elif tag == 0xB:
                if not stack:
                    err("pop_underflow", f"Pop at byte {start} without a matching Push", start)
                else:
                    g = stack.pop()
            else:
                warnings.append(f"reserved global item tag 0x{tag:X} at byte {start} ignored")
            continue

        if itype == 2:  # local
            page = (uval >> 16) if size == 4 else None
            if tag == 0x0:
                usages.append((page, uval & 0xFFFF))
            elif tag == 0x1:
                usage_min = (page, uval & 0xFFFF)
            elif tag == 0x2:
                if usage_min is None:
                    err("usage_range", f"Usage Maximum at byte {start} without a Usage Minimum", start)
                else:
                    lo, hi = usage_min[1], uval & 0xFFFF
                    if hi < lo or hi - lo >= MAX_USAGE_RANGE:
                        err("usage_range", f"usage range 0x{lo:04X}..0x{hi:04X} at byte {start} is "
                                           f"empty or wider than {MAX_USAGE_RANGE}", start)
                    else:
                        usages.extend((usage_min[0], u) for u in range(lo, hi + 1))
                    usage_min = None
            # designators, strings and delimiters carry nothing a sensor decoder needs
            continue

        if itype == 3:
            warnings.append(f"reserved item type at byte {start} (prefix 0x{prefix:02X}) ignored")
            continue

        # main items
        resolved = [((p if p is not None else g.usage_page), u) for p, u in usages]
        if usage_min is not None:
            err("usage_range", f"Usage Minimum without a Usage Maximum before byte {start}", start)
        usages, usage_min = [], None
        if tag == 0xA:  # collection
            cpage, cusage = resolved[0] if resolved else (g.usage_page, 0)
            parent_sensor = collections[-1].sensor_index if collections else None
            sensor_index = parent_sensor
            if cpage == SENSOR_PAGE and 0x02 <= cusage <= 0xFF:
                sensor_index = len(sensors)
                sensors.append(_SensorBuilder(cusage))
            if not collections and top is None:
                top = (cpage, cusage)
            collections.append(_Collection(uval, cpage, cusage, sensor_index))
        elif tag == 0xC:
            if not collections:
                err("unbalanced_collection", f"End Collection at byte {start} without an open collection", start)
            else:
                collections.pop()
        elif tag in _MAIN_TYPES:
            type_ = _MAIN_TYPES[tag]
            if g.report_size == 0 or g.report_count == 0:
                warnings.append(f"{type_} item at byte {start} has Report Size {g.report_size} and "
                                f"Report Count {g.report_count}: it carries no data")
                continue
            if not collections:
                warnings.append(f"{type_} item at byte {start} is outside any collection")
            rid = g.report_id if uses_ids else None
            key = (type_, rid)
            offset = offsets.get(key, 0)
            sensor_index = collections[-1].sensor_index if collections else None
            logical_max = g.logical_max_s if g.logical_min < 0 else g.logical_max_u
            common = dict(type=type_, report_id=rid, bit_size=g.report_size, logical_min=g.logical_min,
                          logical_max=logical_max, unit=g.unit, unit_exponent=g.unit_exponent, flags=uval,
                          sensor_index=sensor_index)
            new: list[HidField] = []
            if uval & 0x01 and not resolved:
                new.append(HidField(usage_page=g.usage_page, usage=0, bit_offset=offset,
                                    count=g.report_count, **common))
            elif not uval & 0x02:  # array: values are selector indices
                enclosing = collections[-1] if collections else None
                if enclosing is not None and enclosing.ctype == 2 and enclosing.usage:
                    apage, ausage = enclosing.usage_page, enclosing.usage
                elif resolved:
                    apage, ausage = resolved[0]
                else:
                    apage, ausage = g.usage_page, 0
                new.append(HidField(usage_page=apage, usage=ausage, bit_offset=offset, count=g.report_count,
                                    selectors=tuple(u for _, u in resolved), **common))
            else:
                if not resolved:
                    warnings.append(f"{type_} item at byte {start} has data but no usage")
                    resolved = [(g.usage_page, 0)]
                i = 0
                while i < g.report_count:
                    page, u = resolved[min(i, len(resolved) - 1)]
                    j = i + 1
                    while j < g.report_count and resolved[min(j, len(resolved) - 1)] == (page, u):
                        j += 1
                    new.append(HidField(usage_page=page, usage=u, bit_offset=offset + i * g.report_size,
                                        count=j - i, **common))
                    i = j
            offsets[key] = offset + g.report_size * g.report_count
            fields.extend(new)
            if sensor_index is not None:
                sensors[sensor_index].fields.extend(new)
        else:
            warnings.append(f"reserved main item tag 0x{tag:X} at byte {start} ignored")

    if collections:
        err("unclosed_collection", f"{len(collections)} collection(s) still open at the end of the descriptor", n)
    if stack:
        warnings.append(f"{len(stack)} Push item(s) without a Pop")
    if fields_before_ids:
        err("report_id_mixed", "some main items come before the first Report ID: their reports have no ID", None)
    if n == 0:
        err("empty", "the descriptor is empty", 0)

    built = []
    for idx, s in enumerate(sensors):
        inputs = [f for f in s.fields if f.type == "input"]
        rid = (inputs or s.fields or [None])[0]
        built.append(HidSensor(kind=SENSOR_KINDS.get(s.usage, "other"), usage=s.usage,
                               report_id=rid.report_id if rid is not None else None,
                               fields=tuple(s.fields), index=idx))
    return DescriptorView(
        fields=tuple(fields), sensors=tuple(built), uses_report_ids=uses_ids, report_bits=dict(offsets),
        errors=tuple(errors), warnings=tuple(warnings),
        top_usage_page=top[0] if top else None, top_usage=top[1] if top else None, descriptor_bytes=n,
    )


# --------------------------------------------------------------------------------------- decoding

@dataclass(frozen=True, slots=True)
class FieldValue:
    """The values of one input field in one report."""

    usage: int
    raw: tuple[int, ...]
    scaled: tuple[float | None, ...]
    """raw * 10**unit_exponent; None where a null-state field is out of its logical range."""
    unit: int
    unit_exponent: int
    selected: tuple[int | None, ...] = ()
    """Array fields: the selector usage each value picks (None: no selection / out of range)."""


@dataclass(frozen=True, slots=True)
class SensorReading:
    """What one input report said for one sensor collection."""

    kind: str
    usage: int
    """Sensor collection usage (0 for fields outside any sensor collection)."""
    report_id: int | None
    values: tuple[FieldValue, ...]
    sensor_index: int | None = None

    def get(self, usage: int) -> FieldValue | None:
        for v in self.values:
            if v.usage == usage:
                return v
        return None


def _extract(bits: int, offset: int, size: int, signed: bool) -> int:
    raw = (bits >> offset) & ((1 << size) - 1)
    return _signed(raw, size) if signed else raw


def decode_report(view: DescriptorView, report: bytes) -> list[SensorReading] | DecodeError:
    """Decodes one input report (report ID byte first when the descriptor uses IDs).

    A report longer than the descriptor says is accepted (Windows pads reports to the longest);
    a shorter one is a `truncated` error, never a partial reading.
    """
    report = bytes(report)
    if not report:
        return DecodeError("truncated", "empty input report")
    if view.uses_report_ids:
        rid: int | None = report[0]
        payload = report[1:]
    else:
        rid, payload = None, report
    need_bits = view.report_bits.get(("input", rid))
    if need_bits is None:
        known = ", ".join(str(r) for r in view.report_ids("input")) or "none"
        return DecodeError("unknown_report", f"input report ID {rid} is not in the descriptor (input IDs: {known})")
    need = (need_bits + 7) // 8
    if len(payload) < need:
        return DecodeError("truncated", f"input report {rid} has {len(payload)} data bytes, the descriptor says {need}")
    bits = int.from_bytes(payload, "little")
    groups: dict[int | None, list[FieldValue]] = {}
    for f in view.fields:
        if f.type != "input" or f.report_id != rid or f.is_padding:
            continue
        raws = tuple(_extract(bits, f.bit_offset + i * f.bit_size, f.bit_size, f.is_signed) for i in range(f.count))
        if f.selectors or (not f.flags & 0x02):
            selected = tuple(
                f.selectors[r - f.logical_min] if 0 <= r - f.logical_min < len(f.selectors) else None for r in raws
            )
            value = FieldValue(f.usage, raws, tuple(float(r) for r in raws), f.unit, f.unit_exponent, selected)
        else:
            scale = 10.0 ** f.unit_exponent
            lo, hi = min(f.logical_min, f.logical_max), max(f.logical_min, f.logical_max)
            scaled = tuple(
                None if f.has_null_state and not lo <= r <= hi else r * scale for r in raws
            )
            value = FieldValue(f.usage, raws, scaled, f.unit, f.unit_exponent)
        groups.setdefault(f.sensor_index, []).append(value)
    out = []
    for sensor_index, values in groups.items():
        if sensor_index is None:
            out.append(SensorReading("other", 0, rid, tuple(values), None))
        else:
            s = view.sensors[sensor_index]
            out.append(SensorReading(s.kind, s.usage, rid, tuple(values), sensor_index))
    return out


def quantity_of(usage: int) -> str:
    """Which physical quantity a data usage carries (the key of the unit conversion table)."""
    base = usage & 0x0FFF
    if 0x0452 <= base <= 0x0455:
        return "accel_g"
    if 0x0456 <= base <= 0x0459:
        return "gyro_dps"
    if 0x0484 <= base <= 0x0487:
        return "mag_ut"
    if 0x0471 <= base <= 0x0481:
        return "angle_deg"
    if base in (0x0431, 0x0432):
        return "pressure_pa"
    if base == 0x0434:
        return "temperature_c"
    if base == TIMESTAMP:
        return "time_s"
    if base in (REPORT_INTERVAL, 0x0304):
        return "interval_ms"
    return "unitless"


def to_studio_units(usage: int, unit: int, scaled: float) -> tuple[float, bool]:
    """Converts a scaled field value to the studio unit of its quantity.

    Returns (value, unit_known). An unknown or mismatched Unit is treated as the HID sensor
    default for that quantity and reported as unit_known=False, so callers can count it.
    """
    table = _CONVERSIONS[quantity_of(usage)]
    if not table:
        return scaled, True
    known = unit in table
    mul, add = table[unit] if known else table[UNIT_NONE]
    return scaled * mul + add, known


# --------------------------------------------------------------------------------------- feature reports

def _field_in_report(view: DescriptorView, type_: str, report_id: int | None, usage: int) -> HidField | None:
    for f in view.fields:
        if f.type == type_ and f.report_id == report_id and f.usage == usage and not f.is_padding:
            return f
    return None


def build_feature_report(
    view: DescriptorView,
    report_id: int | None,
    current: bytes | None,
    updates: Mapping[int, float | int],
) -> bytes | DecodeError:
    """The feature report `report_id` with `updates` written into it, report ID byte first.

    - `current` is the report as read with get_feature_report (report ID first when IDs are
      used); the other fields keep their values. Without it they are zero, which for sensor
      properties can mean "no events" or "power off": read the current report first.
    - Keys are 16-bit usages. Variable fields take a value in their scaled units (the value
      before unit conversion; it is divided by 10**unit_exponent and rounded). Array fields
      (keyed by their logical collection usage, e.g. 0x0316 reporting state) take the selector
      usage to choose (e.g. 0x0841 all events).
    """
    nbytes = view.report_bytes("feature", report_id)
    if nbytes == 0:
        return DecodeError("no_field", f"the descriptor has no feature report {report_id}")
    head = 1 if view.uses_report_ids else 0
    if current is not None:
        current = bytes(current)
        if head and current and current[0] != (report_id or 0):
            return DecodeError("length", f"current feature report starts with ID {current[0]}, not {report_id}")
        body = current[head:]
        if len(body) < nbytes:
            return DecodeError("truncated", f"current feature report {report_id} has {len(body)} data bytes, "
                                            f"the descriptor says {nbytes}")
        body = body[:nbytes]
    else:
        body = bytes(nbytes)
    bits = int.from_bytes(body, "little")
    for usage, value in updates.items():
        f = _field_in_report(view, "feature", report_id, usage)
        if f is None:
            return DecodeError("no_field", f"feature report {report_id} has no field with usage 0x{usage:04X}")
        if not f.flags & 0x02:
            try:
                raw = f.logical_min + f.selectors.index(int(value))
            except ValueError:
                return DecodeError("range", f"0x{int(value):04X} is not a selector of feature 0x{usage:04X}")
        else:
            if not math.isfinite(float(value)):
                return DecodeError("range", f"value {value} for feature 0x{usage:04X} is not finite")
            raw = round(float(value) / 10.0 ** f.unit_exponent)
        lo, hi = (f.logical_min, f.logical_max) if f.logical_min <= f.logical_max else (f.logical_min, f.logical_min)
        width_lo = -(1 << (f.bit_size - 1)) if f.is_signed else 0
        width_hi = (1 << (f.bit_size - 1)) - 1 if f.is_signed else (1 << f.bit_size) - 1
        if not (lo <= raw <= hi and width_lo <= raw <= width_hi):
            return DecodeError("range", f"raw value {raw} for feature 0x{usage:04X} is outside its logical range "
                                        f"{f.logical_min}..{f.logical_max}")
        mask = (1 << f.bit_size) - 1
        bits = (bits & ~(mask << f.bit_offset)) | ((raw & mask) << f.bit_offset)
    prefix = bytes([report_id or 0]) if head else b""
    return prefix + bits.to_bytes(nbytes, "little")


def feature_updates(
    sensor: HidSensor,
    *,
    interval_ms: float | None = None,
    start_reporting: bool = False,
) -> dict[int, float | int]:
    """The feature values to write to `sensor` for a report interval and/or to start reporting.

    `start_reporting` selects "all events" reporting and D0 full power where the sensor offers
    them (Windows and Linux do this before a sensor sends input reports). Properties the sensor
    lacks are left out, so an empty dict means there is nothing to set.
    """
    out: dict[int, float | int] = {}
    if interval_ms is not None:
        f = sensor.field_for(REPORT_INTERVAL, "feature")
        if f is not None:
            table = _CONVERSIONS["interval_ms"]
            mul = table.get(f.unit, table[UNIT_NONE])[0]
            out[REPORT_INTERVAL] = interval_ms / mul
    if start_reporting:
        for usage, selector in ((REPORTING_STATE, REPORTING_ALL_EVENTS), (POWER_STATE, POWER_D0_FULL)):
            f = sensor.field_for(usage, "feature")
            if f is not None and selector in f.selectors:
                out[usage] = selector
    return out


def report_interval_feature(
    view: DescriptorView, sensor: HidSensor, interval_ms: float, current: bytes | None = None
) -> bytes | DecodeError:
    """The feature report that sets `sensor`'s report interval (ms), or why it cannot be set."""
    updates = feature_updates(sensor, interval_ms=interval_ms)
    if not updates:
        return DecodeError("no_field", f"the {sensor.kind} sensor (0x{sensor.usage:02X}) has no report interval feature")
    f = sensor.field_for(REPORT_INTERVAL, "feature")
    assert f is not None
    return build_feature_report(view, f.report_id, current, updates)


# --------------------------------------------------------------------------------------- stream framing

def frame_report(report: bytes) -> bytes:
    """One input report in the HID byte-stream framing: u16 little-endian length, then the report."""
    return len(report).to_bytes(2, "little") + bytes(report)


def frame_descriptor(descriptor: bytes) -> bytes:
    """The report descriptor as a frame: u16 little-endian (0x8000 | length), then the bytes."""
    return (0x8000 | len(descriptor)).to_bytes(2, "little") + bytes(descriptor)


class HidFrameParser:
    """Splits the HID byte-stream framing back into ('report' | 'descriptor', bytes) frames.

    A header whose length is 0 or above MAX_FRAME_BYTES, or (once a descriptor is known via
    `expect_ids`) a report starting with an unknown report ID, is not a frame: one byte is
    dropped and counted in `garbage_bytes`, and parsing resynchronises on the next byte.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.garbage_bytes = 0
        self.expect_ids: frozenset[int] | None = None
        """Input report IDs a frame may start with (None: anything)."""

    def feed(self, chunk: bytes) -> list[tuple[str, bytes] | DecodeError]:
        self._buf += chunk
        out: list[tuple[str, bytes] | DecodeError] = []
        dropped_at: int | None = None
        dropped = 0
        while len(self._buf) >= 2:
            header = self._buf[0] | (self._buf[1] << 8)
            is_desc = bool(header & 0x8000)
            length = header & 0x7FFF
            plausible = 0 < length <= MAX_FRAME_BYTES
            if plausible and not is_desc and self.expect_ids is not None and len(self._buf) > 2:
                plausible = self._buf[2] in self.expect_ids
            if not plausible:
                if dropped_at is None:
                    dropped_at = self.garbage_bytes
                del self._buf[0]
                dropped += 1
                self.garbage_bytes += 1
                continue
            if len(self._buf) < 2 + length:
                break
            frame = bytes(self._buf[2:2 + length])
            del self._buf[:2 + length]
            if dropped:
                out.append(DecodeError("garbage", f"{dropped} byte(s) outside any HID frame skipped", None))
                dropped, dropped_at = 0, None
            out.append(("descriptor" if is_desc else "report", frame))
        if dropped:
            out.append(DecodeError("garbage", f"{dropped} byte(s) outside any HID frame skipped", None))
        return out

    @property
    def pending_bytes(self) -> int:
        return len(self._buf)


# --------------------------------------------------------------------------------------- hex text

_C_COMMENT = re.compile(r"/\*.*?\*/", re.S)
_LINE_COMMENT = re.compile(r"(//|#|;).*?$", re.M)
_TOKEN_SPLIT = re.compile(r"[\s,]+")


def parse_hex_bytes(text: str) -> bytes | DecodeError:
    """Bytes from descriptor text: hex pairs, `0x` literals, commas, comments, or a C array.

    - Comments (`/* */`, `//`, `#`, `;` to the end of the line) are dropped; so are C
      declarations around the first `{ ... }` when there is one.
    - When any token has a `0x` prefix, the text is read the C way: `0x..` is hex and a bare
      number is decimal (the Linux descriptors write `0x75, 8`). Otherwise every token is hex,
      and a long run like `05200973` is split into byte pairs.
    """
    body = _C_COMMENT.sub(" ", text)
    body = _LINE_COMMENT.sub(" ", body)
    if "{" in body:
        inside = body.split("{", 1)[1]
        if "}" not in inside:
            return DecodeError("syntax", "a '{' without its closing '}'")
        body = inside.split("}", 1)[0]
    tokens = [t for t in _TOKEN_SPLIT.split(body) if t]
    c_style = any(t[:2].lower() == "0x" for t in tokens)
    out = bytearray()
    for t in tokens:
        try:
            if t[:2].lower() == "0x":
                value = int(t[2:], 16)
            elif c_style:
                if not t.isdigit():
                    raise ValueError
                value = int(t, 10)
            else:
                if len(t) % 2 or not re.fullmatch(r"[0-9A-Fa-f]+", t):
                    raise ValueError
                out += bytes.fromhex(t)
                continue
        except ValueError:
            return DecodeError("syntax", f"{t!r} is not a byte (hex pairs, 0x.. or C-array numbers)")
        if not 0 <= value <= 0xFF:
            return DecodeError("syntax", f"{t!r} does not fit in a byte")
        out.append(value)
    return bytes(out)
