"""A magnetic calibration as text for the libraries people flash (ArduPilot, x-io Fusion, Adafruit), and read back.

The studio's model is mag_cal = invW · (mag_raw − V), µT, board axes. Each formatter writes it the way
that library applies it, so the library's calibrated field is the studio's (times 10 for ArduPilot's
mGauss). One function per format, each returning text; the CLI (`studio magcal --export`) and the page
call the same ones:

- `ardupilot_params(cal)`: a Mission Planner `.param` file, `NAME,VALUE` lines. ArduPilot
  (libraries/AP_Compass/AP_Compass.cpp, Compass::correct_field) adds the offsets, then multiplies by the
  symmetric matrix [[DIA_X, ODI_X, ODI_Y], [ODI_X, DIA_Y, ODI_Z], [ODI_Y, ODI_Z, DIA_Z]], in mGauss:
  COMPASS_OFS = −V·10, the matrix = invW (dimensionless). Between the two, current ArduPilot multiplies
  by COMPASS_SCALE when it is set (0 < scale, documented range 0–1.3): the file sets it to 1, so a scale
  left from an earlier ArduPilot calibration does not rescale this one. A non-symmetric invW is written as
  its symmetric part (the file says so, and `export_notes` too). COMPASS_OFFS_MAX (default 1800 mGauss,
  documented range 500–3000) bounds |COMPASS_OFS| at arming: the advice stays inside that range.
- `fusion_c(cal)`: C for x-io Fusion 1.2 and later, `const FusionMatrix softIronMatrix = {...};`
  (row-major) and `const FusionVector hardIronOffset = {...};`, applied as softIronMatrix · (uncalibrated −
  hardIronOffset): softIronMatrix = invW, hardIronOffset = V, µT. The function that applies them is
  FusionModelMagnetic (Fusion/FusionModel.h) from v1.3, FusionCalibrationMagnetic (FusionCalibration.h) in
  v1.2.x; the Python package imufusion (1.3.x) has it as `imufusion.model_magnetic`.
- `fusion_c(cal, FUSION_1_1)`: the same for Fusion up to 1.1.2, whose FusionCalibrationMagnetic applied
  softIronMatrix · uncalibrated − hardIronOffset (the hard iron subtracted after the soft iron; Fusion
  issue #103, changed by pull request #121 for 1.2). There hardIronOffset = invW · V: writing V would leave
  the field off by (invW − I) · V, 12 µT for a phone's 400 µT hard iron and 3 % soft iron.
- `adafruit_c(cal)`: C assignments for Adafruit_Sensor_Calibration, `cal.mag_hardiron[i]` (µT),
  `cal.mag_softiron[i]` (row-major, 9) and `cal.mag_field` (µT), applied by
  Adafruit_Sensor_Calibration::calibrate(sensors_event_t&) as x = m.x − mag_hardiron[0] (y, z alike), then
  row i of mag_softiron times (x, y, z): mag_hardiron = V, mag_softiron = invW, mag_field = B. What
  saveCalibration() keeps depends on the backend: the EEPROM one (Adafruit_Sensor_Calibration_EEPROM) stores
  the diagonal and the upper triangle (mag_softiron[0], [4], [8], [1], [2], [5]) and mirrors them on load, so
  a non-symmetric invW comes back with its lower triangle replaced; the SDFat one (JSON on a card) keeps
  all 9.
- `magcal_json(cal, reasons)`: the DESIGN.md `studio magcal --json` object of an accepted calibration
  (`result_object` builds the dict; `studio magcal --json` prints the same).

Numbers are written with 9 significant digits (`%.9g`): every float32 the libraries hold is exact, and a
double is within 5·10⁻¹⁰ of its value, far inside the 10⁻³ µT the tests ask for. The text is ASCII.

`load_calibration_file(path)` reads a calibration back from a `studio magcal --json` result, a board's
stored file (studio/calibration/store.py: sections → magnetic → current) or a bare `MagCalibration.to_json`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from studio.calibration.magnetic import MagCalibration

MGAUSS_PER_UT = 10.0
"""1 µT = 10 mGauss (1 gauss = 100 µT)."""
ARDUPILOT_OFFSETS_MAX_MGAUSS = 1800.0
"""ArduPilot's default COMPASS_OFFS_MAX: a longer offset vector fails its pre-arm check."""
ARDUPILOT_OFFSETS_MAX_RANGE_MGAUSS = (500.0, 3000.0)
"""COMPASS_OFFS_MAX's documented range (AP_Compass.cpp, @Range: 500 3000)."""
FUSION_1_2 = "1.2"
"""x-io Fusion 1.2 and later: calibrated = softIronMatrix · (uncalibrated − hardIronOffset)."""
FUSION_1_1 = "1.1"
"""x-io Fusion up to 1.1.2: calibrated = softIronMatrix · uncalibrated − hardIronOffset."""
SYMMETRY_TOLERANCE = 1e-9
"""Largest |invW[i][j] − invW[j][i]| still called symmetric (the NXP solvers give exact symmetry)."""

RESULT_KEYS = ("accepted", "model", "hard_iron_ut", "soft_iron_inv", "field_ut", "fit_error_pct", "gaps_pct",
               "variance_pct", "wobble_pct", "points_used", "reasons")
"""The `studio magcal --json` keys, in order (DESIGN.md)."""


def _num(v: float) -> str:
    """9 significant digits, no negative zero (a param-file or JSON-style number)."""
    v = float(v)
    if v == 0.0:
        v = 0.0
    return format(v, ".9g")


def _c_float(v: float) -> str:
    """A C float literal: 1.0f, -0.0303520001f, 1e-05f."""
    s = _num(v)
    if not any(ch in s for ch in ".e"):
        s += ".0"
    return s + "f"


def _matrix(cal: MagCalibration) -> list[list[float]]:
    return [[float(c) for c in row] for row in cal.soft_iron_inv]


def is_symmetric(cal: MagCalibration, tol: float = SYMMETRY_TOLERANCE) -> bool:
    w = _matrix(cal)
    return all(abs(w[i][j] - w[j][i]) <= tol for i in range(3) for j in range(i + 1, 3))


def symmetric_part(cal: MagCalibration) -> list[list[float]]:
    """(invW + invWᵀ) / 2."""
    w = _matrix(cal)
    return [[0.5 * (w[i][j] + w[j][i]) for j in range(3)] for i in range(3)]


def _check_finite(cal: MagCalibration) -> None:
    numbers = list(cal.hard_iron_ut) + [c for row in cal.soft_iron_inv for c in row] + [cal.field_ut]
    if not all(math.isfinite(float(c)) for c in numbers):
        raise ValueError("a calibration value is not finite")


def _about(cal: MagCalibration) -> str:
    model = f"{cal.model}-element model" if cal.model else "uncalibrated default"
    when = f", created {cal.created_utc}" if cal.created_utc else ""
    return f"{model}, B = {_num(round(cal.field_ut, 3))} uT, fit error {cal.fit_error_pct:.2f} %{when}"


def ardupilot_params(cal: MagCalibration) -> str:
    """Mission Planner `.param` text (`#` comment lines, then NAME,VALUE lines) for compass 1, in mGauss.

    ArduPilot, Compass::correct_field: field += offsets; field = mat · field, with mat the symmetric
    [[DIA_X, ODI_X, ODI_Y], [ODI_X, DIA_Y, ODI_Z], [ODI_Y, ODI_Z, DIA_Z]]. Raises ValueError on a
    non-finite calibration.
    """
    _check_finite(cal)
    w = symmetric_part(cal)
    ofs = [-float(v) * MGAUSS_PER_UT for v in cal.hard_iron_ut]
    lines = [
        "# Sensor Fusion Studio magnetic calibration for ArduPilot (Mission Planner .param file, NAME,VALUE)",
        f"# {_about(cal)}",
        "# Applied by AP_Compass (Compass::correct_field): field += COMPASS_OFS, then",
        "# field = [[DIA_X, ODI_X, ODI_Y], [ODI_X, DIA_Y, ODI_Z], [ODI_Y, ODI_Z, DIA_Z]] * field.",
        "# Units: mGauss (1 uT = 10 mGauss); the matrix is dimensionless. COMPASS_OFS = -V, matrix = invW of",
        "# the studio's mag_cal = invW * (mag_raw - V). These are compass 1's parameters (compass 2: COMPASS_OFS2_X",
        "# ..., compass 3: COMPASS_OFS3_X ...). The axes are the board's as the studio read them: ArduPilot applies",
        "# the parameters after rotating the sensor into its body frame, which must be those axes.",
    ]
    lines.append("# COMPASS_SCALE is set to 1 (no scaling): ArduPilot multiplies the offset field by it before the")
    lines.append("# matrix, and a scale left from an earlier calibration would rescale this one.")
    if not is_symmetric(cal):
        lines.append("# invW is not symmetric: ArduPilot's matrix is, so its symmetric part (invW + invW^T)/2 is written.")
    advice = _offsets_max_advice(math.sqrt(sum(o * o for o in ofs)))
    if advice:
        lines.append(f"# {advice}")
    values = [
        ("COMPASS_OFS_X", ofs[0]), ("COMPASS_OFS_Y", ofs[1]), ("COMPASS_OFS_Z", ofs[2]),
        ("COMPASS_DIA_X", w[0][0]), ("COMPASS_DIA_Y", w[1][1]), ("COMPASS_DIA_Z", w[2][2]),
        ("COMPASS_ODI_X", w[0][1]), ("COMPASS_ODI_Y", w[0][2]), ("COMPASS_ODI_Z", w[1][2]),
        ("COMPASS_SCALE", 1.0),
    ]
    lines += [f"{name},{_num(v)}" for name, v in values]
    return "\n".join(lines) + "\n"


def _offsets_max_advice(length_mgauss: float) -> str | None:
    """What to do about COMPASS_OFFS_MAX for offsets this long (mGauss), inside its documented range; None
    when the default passes."""
    low, high = ARDUPILOT_OFFSETS_MAX_RANGE_MGAUSS
    if not length_mgauss > ARDUPILOT_OFFSETS_MAX_MGAUSS:
        return None
    if length_mgauss <= high:
        need = min(high, math.ceil(length_mgauss / 100.0) * 100.0)
        return (f"The offsets are {length_mgauss:.0f} mGauss long, above ArduPilot's default COMPASS_OFFS_MAX "
                f"({ARDUPILOT_OFFSETS_MAX_MGAUSS:.0f}), which fails its pre-arm check: set COMPASS_OFFS_MAX to "
                f"{need:.0f} (its range is {low:.0f}-{high:.0f}).")
    return (f"The offsets are {length_mgauss:.0f} mGauss long, beyond the largest COMPASS_OFFS_MAX ArduPilot "
            f"documents ({high:.0f}; range {low:.0f}-{high:.0f}): no setting passes its pre-arm check, so mount the "
            "compass away from the magnetised part (or use an external compass).")


def fusion_c(cal: MagCalibration, version: str = FUSION_1_2) -> str:
    """C initialisers for x-io Fusion: softIronMatrix (row-major invW) and hardIronOffset (µT): V for
    Fusion 1.2 and later (`FUSION_1_2`), invW·V for Fusion up to 1.1.2 (`FUSION_1_1`)."""
    _check_finite(cal)
    if version not in (FUSION_1_2, FUSION_1_1):
        raise ValueError(f"unknown Fusion version {version!r}: use {FUSION_1_2} (1.2 and later) or {FUSION_1_1}")
    w = _matrix(cal)
    v = [float(c) for c in cal.hard_iron_ut]
    if version == FUSION_1_1:
        v = [sum(w[i][j] * v[j] for j in range(3)) for i in range(3)]
        how = (" * For x-io Fusion up to v1.1.2, whose FusionCalibrationMagnetic(uncalibrated, softIronMatrix,\n"
               " * hardIronOffset) = softIronMatrix * uncalibrated - hardIronOffset (hard iron after the soft iron):\n"
               " * so hardIronOffset = invW * V here. For Fusion 1.2 and later use --export fusion instead.\n")
    else:
        how = (" * For x-io Fusion v1.2 and later: apply with FusionModelMagnetic(uncalibrated, softIronMatrix,\n"
               " * hardIronOffset) (Fusion/FusionModel.h, v1.3+; imufusion.model_magnetic in Python) or, in v1.2.x,\n"
               " * FusionCalibrationMagnetic (Fusion/FusionCalibration.h); both give\n"
               " *   softIronMatrix * (uncalibrated - hardIronOffset).\n"
               " * Fusion up to v1.1.2 subtracted the hard iron after the soft iron: use --export fusion-1.1 there.\n")
    rows = ",\n".join("    " + ", ".join(_c_float(c) for c in row) for row in w)
    return (
        "/* Sensor Fusion Studio magnetic calibration for x-io Fusion\n"
        f" * {_about(cal)}\n"
        + how +
        " * Units: uT (feed the magnetometer in uT, or scale hardIronOffset to its unit; 1 uT = 0.01 gauss).\n"
        " * softIronMatrix is row-major (xx, xy, xz, yx, ...). Axes: the board's, as the studio read them. */\n"
        f"const FusionMatrix softIronMatrix = {{\n{rows}\n}};\n"
        f"const FusionVector hardIronOffset = {{{', '.join(_c_float(c) for c in v)}}};\n"
    )


def adafruit_c(cal: MagCalibration, name: str = "cal") -> str:
    """C assignments for an Adafruit_Sensor_Calibration object `name`: mag_hardiron, mag_softiron, mag_field."""
    _check_finite(cal)
    w = [c for row in _matrix(cal) for c in row]
    v = [float(c) for c in cal.hard_iron_ut]
    lines = [
        "// Sensor Fusion Studio magnetic calibration for Adafruit_Sensor_Calibration",
        f"// {_about(cal)}",
        "// Applied by Adafruit_Sensor_Calibration::calibrate(sensors_event_t&): x = mag.x - mag_hardiron[0]",
        "// (y, z alike), then mag.x = x*mag_softiron[0] + y*mag_softiron[1] + z*mag_softiron[2], mag.y with",
        "// [3..5], mag.z with [6..8]. Units: uT; mag_softiron is row-major. Assign after cal.begin(), then",
        f"// {name}.saveCalibration() keeps them.",
    ]
    if not is_symmetric(cal):
        lines.append("// invW is not symmetric: the EEPROM backend's saveCalibration() keeps the diagonal and the upper")
        lines.append("// triangle ([1], [2], [5]) and mirrors them on load (the lower triangle is lost); the SDFat")
        lines.append("// backend keeps all 9.")
    lines += [f"{name}.mag_hardiron[{i}] = {_c_float(v[i])};" for i in range(3)]
    lines += [f"{name}.mag_softiron[{i}] = {_c_float(w[i])};" for i in range(9)]
    lines.append(f"{name}.mag_field = {_c_float(cal.field_ut)};")
    return "\n".join(lines) + "\n"


def result_object(cal: MagCalibration, accepted: bool = True, reasons: Sequence[str] = (),
                  ready_reasons: Sequence[str] | None = None) -> dict:
    """The DESIGN.md `studio magcal --json` object for `cal` (keys `RESULT_KEYS`, in order).

    Added keys: `inclination_deg` when the calibration has one (the input had an accelerometer), and, when
    `ready_reasons` is given (the calibrator's ready rule, the page's: `MagCalProgress.ready_reasons`),
    `ready` (no reason left) and `ready_reasons`.
    """
    obj = {
        "accepted": bool(accepted),
        "model": int(cal.model),
        "hard_iron_ut": [float(v) for v in cal.hard_iron_ut],
        "soft_iron_inv": [[float(v) for v in row] for row in cal.soft_iron_inv],
        "field_ut": float(cal.field_ut),
        "fit_error_pct": float(cal.fit_error_pct),
        "gaps_pct": float(cal.gaps_pct),
        "variance_pct": float(cal.variance_pct),
        "wobble_pct": float(cal.wobble_pct),
        "points_used": int(cal.points_used),
        "reasons": [str(r) for r in reasons],
    }
    if cal.inclination_deg is not None and math.isfinite(float(cal.inclination_deg)):
        obj["inclination_deg"] = float(cal.inclination_deg)
    if ready_reasons is not None:
        obj["ready"] = bool(accepted) and not ready_reasons
        obj["ready_reasons"] = [str(r) for r in ready_reasons]
    return obj


def magcal_json(cal: MagCalibration, reasons: Sequence[str] = (), ready_reasons: Sequence[str] | None = None) -> str:
    """The `studio magcal --json` line of an accepted calibration (one JSON object and a newline)."""
    _check_finite(cal)
    return json.dumps(result_object(cal, True, reasons, ready_reasons)) + "\n"


FORMATS: dict[str, Callable[[MagCalibration], str]] = {
    "ardupilot": ardupilot_params,
    "fusion": fusion_c,
    "fusion-1.1": lambda cal: fusion_c(cal, FUSION_1_1),
    "adafruit": adafruit_c,
    "json": magcal_json,
}
"""`studio magcal --export` names → formatter."""


_COMMENT = {"ardupilot": "# ", "fusion": " * ", "fusion-1.1": " * ", "adafruit": "// "}
"""How each text format continues its opening comment (the Fusion files open with a /* block)."""


def export_text(cal: MagCalibration, fmt: str, reasons: Sequence[str] = (),
                ready_reasons: Sequence[str] | None = None) -> str:
    """`cal` in format `fmt` (a key of FORMATS); ValueError for an unknown format or non-finite values.

    With `ready_reasons` that are not empty (the page's ready rule is not met), the text says so right under
    its title line: a comment line per reason, or `ready: false` and the reasons in the JSON object.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}: use {', '.join(FORMATS)}")
    if fmt == "json":
        return magcal_json(cal, reasons, ready_reasons)
    text = FORMATS[fmt](cal)
    if not ready_reasons:
        return text
    c = _COMMENT[fmt]
    flag = [f"{c}NOT READY: the page would not call this calibration ready yet; calibrate again before relying on it."]
    flag += [f"{c}  {r.encode('ascii', 'replace').decode('ascii')}" for r in ready_reasons]
    title, rest = text.split("\n", 1)
    return title + "\n" + "\n".join(flag) + "\n" + rest


def export_notes(cal: MagCalibration, fmt: str) -> tuple[str, ...]:
    """What a person should know about exporting `cal` as `fmt` (plain sentences; empty when nothing)."""
    notes = []
    if fmt == "ardupilot":
        if not is_symmetric(cal):
            notes.append("invW is not symmetric; ArduPilot's matrix is, so its symmetric part was written")
        advice = _offsets_max_advice(MGAUSS_PER_UT * math.sqrt(sum(float(v) ** 2 for v in cal.hard_iron_ut)))
        if advice:
            notes.append(advice[0].lower() + advice[1:].rstrip("."))
    if fmt == "adafruit" and not is_symmetric(cal):
        notes.append("invW is not symmetric; Adafruit's EEPROM backend keeps only the diagonal and the upper triangle "
                     "(mirrored on load), the SDFat backend all 9 values")
    return tuple(notes)


@dataclass(frozen=True, slots=True)
class LoadedCalibration:
    """A calibration read from a file, with where in it and anything a person should know."""

    calibration: MagCalibration
    source: str
    """"magcal-json" (a `studio magcal --json` result), "store" (a board's file) or "calibration"."""
    warning: str | None = None


def read_calibration(obj: Any) -> LoadedCalibration:
    """The calibration in a parsed JSON document; ValueError with a one-line reason when there is none."""
    if not isinstance(obj, dict):
        raise ValueError("not a calibration: the file holds no JSON object")
    if "sections" in obj:
        sections = obj.get("sections")
        magnetic = sections.get("magnetic") if isinstance(sections, dict) else None
        current = magnetic.get("current") if isinstance(magnetic, dict) else None
        if not isinstance(current, dict):
            raise ValueError("a board calibration file without a magnetic calibration")
        return LoadedCalibration(MagCalibration.from_json(current), "store")
    cal = MagCalibration.from_json(obj)
    if "accepted" in obj:
        warning = None if obj.get("accepted") is True else "it holds a rejected fit (accepted: false)"
        return LoadedCalibration(cal, "magcal-json", warning)
    return LoadedCalibration(cal, "calibration")


def load_calibration_file(path: str | Path) -> LoadedCalibration:
    """`read_calibration` of a file; ValueError with a one-line reason naming the file."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read it ({getattr(exc, 'strerror', None) or exc})") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not JSON ({exc.msg} at line {exc.lineno})") from None
    try:
        return read_calibration(obj)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
