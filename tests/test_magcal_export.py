"""Exports for the libraries people flash (studio/calibration/formats.py, `studio magcal --export`).

Each format test parses the exported text back, applies that library's own formula (written out here from
its source, not by calling studio code) to raw readings in the library's float32, and must get the
studio's calibrated field back: within 1e-3 µT, or 1e-2 mGauss for ArduPilot.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from studio.calibration import formats
from studio.calibration.magnetic import MagCalibration
from studio.cli import main
from studio.calibration.offline import calibrate_samples
from studio.samples import Sample
from tests.magdata import sim_readings, write_csv

KEYS = {"accepted", "model", "hard_iron_ut", "soft_iron_inv", "field_ut", "fit_error_pct", "gaps_pct",
        "variance_pct", "wobble_pct", "points_used", "reasons"}
C_FLOAT = r"[-+]?(?:\d+\.\d*(?:[eE][-+]?\d+)?|\d+[eE][-+]?\d+)f"
"""A C floating literal with the f suffix (needs a dot or an exponent: `1f` is not C)."""


@pytest.fixture(scope="module")
def phone():
    """The simulated phone (|V| ≈ 1000 µT, strong soft iron): raw readings and the studio's calibration."""
    t, accel, mag = sim_readings("phone", 60.0, seed=3)
    samples = [Sample(t_s=float(t[i]), accel_g=tuple(accel[i]), mag_ut=tuple(mag[i])) for i in range(len(mag))]
    cal = calibrate_samples(samples).calibration
    assert cal is not None and cal.model == 10
    return cal, mag[::7]


def studio_calibrated(cal: MagCalibration, raw: np.ndarray) -> np.ndarray:
    """DESIGN.md's model, mag_cal = invW · (mag_raw − V), in float64."""
    return (raw - np.array(cal.hard_iron_ut)) @ np.array(cal.soft_iron_inv).T


def test_ardupilot_param_file_applied_as_correct_field(phone):
    """ArduPilot libraries/AP_Compass/AP_Compass.cpp, Compass::correct_field: in mGauss,
    field += offsets; field = mat · field, mat = [[DIA_X, ODI_X, ODI_Y], [ODI_X, DIA_Y, ODI_Z],
    [ODI_Y, ODI_Z, DIA_Z]] (Vector3f/Matrix3f: float32). The parameters are stored as float32 too."""
    cal, raw = phone
    text = formats.ardupilot_params(cal)
    params = {}
    for line in text.splitlines():
        if not line or line.startswith("#"):
            continue
        name, value = line.split(",")
        params[name] = np.float32(float(value))
    assert set(params) == {f"COMPASS_{k}_{a}" for k in ("OFS", "DIA", "ODI") for a in "XYZ"} | {"COMPASS_SCALE"}
    p = params
    # current ArduPilot (AP_Compass_Backend::correct_field) multiplies by COMPASS_SCALE between the offsets and
    # the matrix; 1 is neutral and inside its documented range 0..1.3
    assert p["COMPASS_SCALE"] == 1.0
    offsets = np.array([p["COMPASS_OFS_X"], p["COMPASS_OFS_Y"], p["COMPASS_OFS_Z"]], dtype=np.float32)
    mat = np.array([[p["COMPASS_DIA_X"], p["COMPASS_ODI_X"], p["COMPASS_ODI_Y"]],
                    [p["COMPASS_ODI_X"], p["COMPASS_DIA_Y"], p["COMPASS_ODI_Z"]],
                    [p["COMPASS_ODI_Y"], p["COMPASS_ODI_Z"], p["COMPASS_DIA_Z"]]], dtype=np.float32)
    field_mgauss = (raw * 10.0).astype(np.float32)  # the driver's reading, mGauss
    field_mgauss = field_mgauss + offsets
    field_mgauss = (mat @ field_mgauss.T).T
    expect = studio_calibrated(cal, raw) * 10.0
    assert np.max(np.abs(field_mgauss - expect)) < 1e-2
    assert p["COMPASS_OFS_X"] == pytest.approx(-10.0 * cal.hard_iron_ut[0], abs=1e-3)  # 1 µT = 10 mGauss
    assert "offsets are" in text and "COMPASS_OFFS_MAX" in text  # |V| ≈ 1000 µT = 10 000 mGauss > 1800


def _c_floats(text: str) -> list[float]:
    literals = re.findall(C_FLOAT, text)
    return [float(s[:-1]) for s in literals]


def test_fusion_c_applied_as_fusion_calibration_magnetic(phone):
    """x-io Fusion, Fusion/FusionCalibration.h, FusionCalibrationMagnetic(uncalibrated, softIronMatrix,
    hardIronOffset) = FusionMatrixMultiplyVector(softIronMatrix, uncalibrated − hardIronOffset); FusionMatrix
    is row-major (element.xx, xy, xz, yx, …), float32."""
    cal, raw = phone
    text = formats.fusion_c(cal)
    m = re.search(r"const FusionMatrix softIronMatrix = \{([^}]*)\};", text)
    h = re.search(r"const FusionVector hardIronOffset = \{([^}]*)\};", text)
    assert m and h
    soft_items = [s.strip() for s in m.group(1).split(",")]
    hard_items = [s.strip() for s in h.group(1).split(",")]
    assert len(soft_items) == 9 and len(hard_items) == 3
    assert all(re.fullmatch(C_FLOAT, s) for s in soft_items + hard_items)
    soft = np.array([float(s[:-1]) for s in soft_items], dtype=np.float32).reshape(3, 3)
    hard = np.array([float(s[:-1]) for s in hard_items], dtype=np.float32)
    u = raw.astype(np.float32) - hard
    out = np.column_stack([soft[0, 0] * u[:, 0] + soft[0, 1] * u[:, 1] + soft[0, 2] * u[:, 2],
                           soft[1, 0] * u[:, 0] + soft[1, 1] * u[:, 1] + soft[1, 2] * u[:, 2],
                           soft[2, 0] * u[:, 0] + soft[2, 1] * u[:, 1] + soft[2, 2] * u[:, 2]])
    assert np.max(np.abs(out - studio_calibrated(cal, raw))) < 1e-3
    assert "uT" in text


def test_adafruit_c_applied_as_sensor_calibration_calibrate(phone):
    """Adafruit_Sensor_Calibration.cpp, Adafruit_Sensor_Calibration::calibrate(sensors_event_t&):
    x = event.magnetic.x − mag_hardiron[0] (y, z alike); mx = x·softiron[0] + y·softiron[1] + z·softiron[2],
    my = x·softiron[3] + y·softiron[4] + z·softiron[5], mz = x·softiron[6] + y·softiron[7] + z·softiron[8]."""
    cal, raw = phone
    text = formats.adafruit_c(cal)
    hard = np.zeros(3, dtype=np.float32)
    soft = np.zeros(9, dtype=np.float32)
    field = None
    seen = set()
    for line in text.splitlines():
        if line.startswith("//") or not line.strip():
            continue
        a = re.fullmatch(r"cal\.(mag_hardiron|mag_softiron)\[(\d)\] = (" + C_FLOAT + ");", line)
        b = re.fullmatch(r"cal\.mag_field = (" + C_FLOAT + ");", line)
        assert a or b, line
        if a:
            (hard if a.group(1) == "mag_hardiron" else soft)[int(a.group(2))] = np.float32(float(a.group(3)[:-1]))
            seen.add((a.group(1), int(a.group(2))))
        else:
            field = float(b.group(1)[:-1])
    assert len(seen) == 12 and field == pytest.approx(cal.field_ut, abs=1e-6)
    r = raw.astype(np.float32)
    x, y, z = r[:, 0] - hard[0], r[:, 1] - hard[1], r[:, 2] - hard[2]
    mx = x * soft[0] + y * soft[1] + z * soft[2]
    my = x * soft[3] + y * soft[4] + z * soft[5]
    mz = x * soft[6] + y * soft[7] + z * soft[8]
    assert np.max(np.abs(np.column_stack([mx, my, mz]) - studio_calibrated(cal, raw))) < 1e-3


def test_json_export_is_the_magcal_json_object(phone):
    """DESIGN.md `studio magcal --json`: mag_cal = invW · (mag_raw − V)."""
    cal, raw = phone
    obj = json.loads(formats.magcal_json(cal, ["a reason"]))
    # DESIGN.md (third round): the result carries inclination_deg when the input had an accelerometer
    assert set(obj) == KEYS | {"inclination_deg"} and obj["accepted"] is True and obj["reasons"] == ["a reason"]
    assert obj["inclination_deg"] == cal.inclination_deg
    w, v = np.array(obj["soft_iron_inv"]), np.array(obj["hard_iron_ut"])
    out = np.einsum("ij,nj->ni", w, raw - v)
    assert np.max(np.abs(out - studio_calibrated(cal, raw))) < 1e-9


def test_a_non_symmetric_matrix_and_awkward_numbers():
    w = ((1.0, 0.25, 0.0), (0.05, 1.0, -0.0), (0.0, 0.0, 1.0))
    cal = MagCalibration(10, (-0.0, 1.0, 1e-5), w, 50.0, 1.0)
    ap = formats.ardupilot_params(cal)
    assert "COMPASS_ODI_X,0.15\n" in ap and "symmetric part" in ap  # (0.25 + 0.05) / 2
    assert "COMPASS_OFS_X,0\n" in ap and "COMPASS_OFS_Y,-10\n" in ap and "COMPASS_OFS_Z,-0.0001\n" in ap
    assert any("symmetric part" in n for n in formats.export_notes(cal, "ardupilot"))
    fusion = formats.fusion_c(cal)
    soft = [s.strip() for s in re.search(r"softIronMatrix = \{([^}]*)\}", fusion).group(1).split(",")]
    assert all(re.fullmatch(C_FLOAT, s) for s in soft)  # 1 → 1.0f, -0.0 → 0.0f
    assert [float(s[:-1]) for s in soft] == [c for row in w for c in row]  # Fusion takes the full matrix
    assert "const FusionVector hardIronOffset = {0.0f, 1.0f, 1e-05f};" in fusion and "-0.0f" not in fusion
    assert formats.export_notes(cal, "fusion") == ()
    ada = formats.adafruit_c(cal)
    softiron = {int(i): float(v[:-1]) for i, v in re.findall(r"cal\.mag_softiron\[(\d)\] = (" + C_FLOAT + ");", ada)}
    assert [softiron[i] for i in range(9)] == [c for row in w for c in row]  # row-major: [1] is invW[0][1]
    assert "cal.mag_hardiron[0] = 0.0f;" in ada and "symmetric" in ada
    with pytest.raises(ValueError):
        formats.fusion_c(MagCalibration(10, (float("nan"), 0.0, 0.0)))
    with pytest.raises(ValueError):
        formats.export_text(cal, "px4")


GCC = shutil.which("gcc")


@pytest.mark.skipif(GCC is None, reason="no C compiler")
def test_the_c_exports_compile_and_give_the_studio_values(phone, tmp_path):
    """The C texts compiled with gcc against Fusion's own type layout (Fusion/FusionMath.h unions) and an
    Adafruit-shaped object; the formulas as in the two tests above, in C floats. The initialisers are flat,
    as in Fusion's own examples (brace elision is C; only -Wmissing-braces would mention it)."""
    cal, raw = phone
    pts = raw[:20]
    rows = ",\n".join("{" + ", ".join(f"{float(c)!r}f" for c in p) + "}" for p in pts)
    src = tmp_path / "t.c"
    src.write_text(f"""
#include <stdio.h>
typedef union {{ float array[3]; struct {{ float x, y, z; }} axis; }} FusionVector;
typedef union {{ float array[3][3]; struct {{ float xx, xy, xz, yx, yy, yz, zx, zy, zz; }} element; }} FusionMatrix;
struct {{ float mag_hardiron[3]; float mag_softiron[9]; float mag_field; }} cal;
{formats.fusion_c(cal)}
static const float raw[][3] = {{ {rows} }};
int main(void) {{
{formats.adafruit_c(cal)}
    for (unsigned i = 0; i < sizeof raw / sizeof raw[0]; i++) {{
        const FusionMatrix s = softIronMatrix;
        float ux = raw[i][0] - hardIronOffset.axis.x, uy = raw[i][1] - hardIronOffset.axis.y,
              uz = raw[i][2] - hardIronOffset.axis.z;
        float fx = s.element.xx * ux + s.element.xy * uy + s.element.xz * uz;
        float fy = s.element.yx * ux + s.element.yy * uy + s.element.yz * uz;
        float fz = s.element.zx * ux + s.element.zy * uy + s.element.zz * uz;
        float x = raw[i][0] - cal.mag_hardiron[0], y = raw[i][1] - cal.mag_hardiron[1], z = raw[i][2] - cal.mag_hardiron[2];
        float *m = cal.mag_softiron;
        printf("%.6f %.6f %.6f %.6f %.6f %.6f\\n", fx, fy, fz, x * m[0] + y * m[1] + z * m[2],
               x * m[3] + y * m[4] + z * m[5], x * m[6] + y * m[7] + z * m[8]);
    }}
    return 0;
}}
""", encoding="utf-8")
    exe = tmp_path / "t"
    built = subprocess.run([GCC, "-std=c99", "-Wall", "-Wno-missing-braces", "-Werror", "-o", str(exe), str(src)], capture_output=True,
                           text=True)
    assert built.returncode == 0, built.stderr
    out = np.loadtxt(subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.splitlines())
    expect = studio_calibrated(cal, pts)
    assert np.max(np.abs(out[:, :3] - expect)) < 1e-3 and np.max(np.abs(out[:, 3:] - expect)) < 1e-3


# --- the CLI ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tumble_csv(tmp_path_factory):
    return write_csv(tmp_path_factory.mktemp("export") / "tumble.csv", *sim_readings("tumble", 60.0, seed=1))


def _run(capsys, *argv):
    code = main([*map(str, argv)])
    c = capsys.readouterr()
    return code, c.out, c.err


def test_cli_export_to_a_file_and_to_stdout(tumble_csv, tmp_path, capsys):
    code, out, _ = _run(capsys, "magcal", tumble_csv, "--json")
    result = json.loads(out)
    v = np.array(result["hard_iron_ut"])
    target = tmp_path / "compass.param"
    code, out, err = _run(capsys, "magcal", tumble_csv, "--export", "ardupilot", "-o", target)
    assert code == 0 and "ACCEPTED" in out  # the summary stays on stdout when the export goes to a file
    lines = dict(ln.split(",") for ln in target.read_text().splitlines() if ln and not ln.startswith("#"))
    assert [float(lines[f"COMPASS_OFS_{a}"]) for a in "XYZ"] == pytest.approx(list(-10.0 * v), abs=1e-4)
    code, out, err = _run(capsys, "magcal", tumble_csv, "--export", "fusion")
    assert code == 0 and out.startswith("/*") and "ACCEPTED" in err and "ACCEPTED" not in out
    hard = [float(s.strip()[:-1]) for s in re.search(r"hardIronOffset = \{([^}]*)\}", out).group(1).split(",")]
    assert hard == pytest.approx(list(v), abs=1e-5)
    code, out, _ = _run(capsys, "magcal", tumble_csv, "--export", "json")
    assert code == 0 and json.loads(out) == result  # --export json is the --json object


def test_cli_export_without_an_accepted_fit_writes_nothing(tmp_path, capsys):
    t, accel, mag = sim_readings("still", 10.0, seed=1)
    still = write_csv(tmp_path / "still.csv", t, accel, mag)
    target = tmp_path / "out.h"
    code, out, err = _run(capsys, "magcal", still, "--export", "adafruit", "-o", target)
    assert code == 2 and not target.exists()
    assert err.startswith("studio: error: no adafruit export written") and err.count("\n") == 1
    code, out, err = _run(capsys, "magcal", still, "--export", "adafruit", "-o", target, "--json")
    assert code == 2 and json.loads(out)["accepted"] is False and not target.exists()  # the result is still shown


@pytest.mark.parametrize("argv", [["--export", "fusion", "--json"], ["-o", "x.h"],
                                  ["--export", "json", "--motioncal-packet", "-"]])
def test_cli_refuses_options_that_share_stdout_or_make_no_sense(tumble_csv, capsys, argv):
    code, out, err = _run(capsys, "magcal", tumble_csv, *argv)
    assert code == 2 and out == "" and err.startswith("studio: error:") and err.count("\n") == 1
