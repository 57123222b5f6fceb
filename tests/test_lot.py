"""The lot report: many simulated still boards with known, different gyro noise → rows, spread and pass rates,
in process, in a process pool and on a Dask LocalCluster, through `studio report A B ... | FOLDER`."""

from __future__ import annotations

import functools
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from studio.analysis.lot import LotRun, evaluate_lot, evaluate_unit, find_recordings, lot_spread, pass_rates
from studio.cli import main
from studio.recording import MAGIC
from studio.samples import Sample
from studio.simulator import BoardParams, SensorModelParams, SimBoard
from studio.simulator.recorded import write_native_recording
from studio.sources import write_csv_samples

RATE_HZ = 100.0
SECONDS = 40.0
GYRO_MDPS_RTHZ = {"unit-a": 12.0, "unit-b": 18.0, "unit-c": 25.0, "unit-d": 32.0, "unit-e": 45.0}
"""The injected gyro noise density of each board; unit-e is a native recording, the others studio CSVs."""
RECORDED = "unit-e"
TRICKY = "unit<b>&"
"""A file name that is markup: the page must show it as text."""


def _board(name: str, density: float, seed: int) -> SimBoard:
    sensors = SensorModelParams(gyro_noise_mdps_rthz=density)
    return SimBoard(BoardParams(profile="still", seed=seed, rate_hz=RATE_HZ, sensors=sensors, name=name))


def _write_csv(path: Path, board: SimBoard) -> None:
    samples = [Sample(t_s=r.t_us * 1e-6, accel_g=r.accel_g, gyro_dps=r.gyro_dps, mag_ut=r.mag_ut)
               for r in board.readings(board.duration_samples(SECONDS))]
    with open(path, "w", newline="") as f:
        write_csv_samples(samples, f)


def _write_recording(path: Path, board: SimBoard) -> None:
    write_native_recording(path, board, SECONDS, chunk_readings=1, hello_host_s=1.0, host_s=lambda t: 1.0 + t + 2e-3)


@pytest.fixture(scope="module")
def lot_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("lot")
    for seed, (name, density) in enumerate(GYRO_MDPS_RTHZ.items()):
        board = _board(name, density, seed)
        if name == RECORDED:
            _write_recording(folder / f"{name}.rec", board)  # no .sfr suffix: found by its magic bytes
        else:
            _write_csv(folder / f"{name}.csv", board)
    (folder / "broken.sfr").write_bytes(MAGIC + bytes(range(256)) * 20)
    (folder / "readme.txt").write_text("not a recording\n")
    return folder


@pytest.fixture(scope="module")
def paths(lot_dir) -> list[str]:
    found = find_recordings([str(lot_dir)])
    assert not isinstance(found, str)
    return found[0]


@pytest.fixture(scope="module")
def rows(paths) -> list[dict]:
    result = evaluate_lot(paths, {}, LotRun(jobs=1))
    assert not isinstance(result, str)
    return result


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _by_unit(rows: list[dict]) -> dict[str, dict]:
    return {r["unit"]: r for r in rows}


def test_a_folder_expands_to_its_recordings_sorted(lot_dir, paths):
    assert [Path(p).name for p in paths] == ["broken.sfr", "unit-a.csv", "unit-b.csv", "unit-c.csv",
                                             "unit-d.csv", "unit-e.rec"]
    _, notes = find_recordings([str(lot_dir)])
    assert notes == [f"{lot_dir}: 6 recordings found"]
    # files given one by one keep the order they are given in
    assert find_recordings([paths[3], paths[1]])[0] == [paths[3], paths[1]]


def test_each_unit_recovers_its_injected_gyro_noise(rows):
    units = _by_unit(rows)
    assert [r["unit"] for r in rows] == ["broken", "unit-a", "unit-b", "unit-c", "unit-d", "unit-e"]
    for name, density in GYRO_MDPS_RTHZ.items():
        row = units[name]
        assert row["error"] is None, row["error"]
        assert row["figures"]["gyro"]["noise_density_mdps_rthz"] == pytest.approx([density] * 3, rel=0.08)
        # the accelerometer is the default part in every unit: 126 µg/√Hz
        assert row["figures"]["accel"]["noise_density_ug_rthz"] == pytest.approx([126.0] * 3, rel=0.08)
    assert "pressure" in units[RECORDED]["figures"] and "pressure" not in units["unit-a"]["figures"]
    json.dumps(rows, allow_nan=False)  # JSON-able, no NaN


def test_an_unreadable_unit_is_a_row_with_its_reason(rows):
    broken = _by_unit(rows)["broken"]
    assert broken["error"] and "broken.sfr" in broken["error"]
    assert broken["figures"] == {} and broken["checks"] == []
    assert sum(r["error"] is None for r in rows) == 5


def test_the_spread_is_that_of_the_unit_values(rows):
    good = [r for r in rows if r["error"] is None]
    spread = lot_spread(rows)["gyro"]["noise_density_mdps_rthz"]
    values = np.array([r["figures"]["gyro"]["noise_density_mdps_rthz"] for r in good])  # units × axes
    assert spread["n"] == [5, 5, 5]
    np.testing.assert_allclose(spread["mean"], values.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(spread["std"], values.std(axis=0, ddof=1), rtol=1e-12)
    np.testing.assert_allclose(spread["worst"], np.abs(values).max(axis=0), rtol=1e-12)
    assert spread["worst_unit"] == ["unit-e"] * 3
    # against the injected densities themselves
    injected = np.array(list(GYRO_MDPS_RTHZ.values()))
    assert np.mean(spread["mean"]) == pytest.approx(injected.mean(), rel=0.05)
    assert np.mean(spread["std"]) == pytest.approx(injected.std(ddof=1), rel=0.10)
    # the offset is signed; worst is its largest magnitude
    offsets = np.array([r["figures"]["gyro"]["mean_dps"] for r in good])
    np.testing.assert_allclose(lot_spread(rows)["gyro"]["mean_dps"]["worst"], np.abs(offsets).max(axis=0))
    # pressure only in the one recording: n 1 and no std
    pressure = lot_spread(rows)["pressure"]["std_pa"]
    assert pressure["n"] == 1 and pressure["std"] is None and pressure["worst_unit"] == RECORDED


def test_pass_rates_count_passes_failures_and_the_unmeasured(paths):
    options = {"datasheet": ["gyro.noise_density_mdps_rthz=28", "pressure.std_pa=100"], "tolerance_pct": 0.0}
    rows = evaluate_lot(paths, options, LotRun(jobs=1))
    rates = {p["key"]: p for p in pass_rates(rows)}
    gyro = rates["gyro.noise_density_mdps_rthz"]
    # 12, 18, 25 pass a strict 28; 32 and 45 fail; the broken unit has no verdict
    assert (gyro["passed"], gyro["failed"], gyro["checked"], gyro["unmeasured"]) == (3, 2, 5, 1)
    assert gyro["rate"] == pytest.approx(0.6) and gyro["failed_units"] == ["unit-d", "unit-e"]
    pressure = rates["pressure.std_pa"]
    assert (pressure["passed"], pressure["checked"], pressure["unmeasured"]) == (1, 1, 5)
    for p in rates.values():
        assert p["passed"] + p["failed"] + p["unmeasured"] == len(rows)


def test_the_process_pool_gives_the_in_process_rows_in_input_order(paths, rows):
    shuffled = [paths[i] for i in (4, 0, 5, 2, 1, 3)]
    pooled = evaluate_lot(shuffled, {}, LotRun(jobs=2))
    assert [r["file"] for r in pooled] == shuffled
    assert pooled == [_by_unit(rows)[Path(p).stem] for p in shuffled]


def test_a_unit_that_raises_costs_only_its_row(paths, monkeypatch):
    import studio.analysis.evaluation as noise

    real = noise.evaluate_input

    def flaky(args):
        if args.input.endswith("unit-b.csv"):
            raise RuntimeError("decoder bug\nsecond line")
        return real(args)

    monkeypatch.setattr(noise, "evaluate_input", flaky)
    row = evaluate_unit(paths[2], {})
    assert row["unit"] == "unit-b" and "RuntimeError: decoder bug" in row["error"]
    assert "\n" not in row["error"]
    assert evaluate_unit(paths[1], {})["error"] is None


def test_the_dask_path_gives_the_same_rows(paths, rows):
    distributed = pytest.importorskip("distributed")
    # processes=True: the workers are separate processes, as on a real cluster (start-up ≈ 3 s)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        on_dask = evaluate_lot(paths, {}, LotRun(dask_scheduler=cluster.scheduler_address))
    assert on_dask == rows


def test_an_unreachable_scheduler_is_a_one_line_error(paths, capsys, monkeypatch):
    pytest.importorskip("distributed")
    import studio.analysis.lot as lot

    monkeypatch.setattr(lot, "LotRun", functools.partial(LotRun, connect_timeout_s=1.0))  # not the default 5 s
    code, out, err = run_cli(capsys, "report", paths[1], paths[2], "-o", "-", "--dask", "tcp://127.0.0.1:9")
    assert code == 2 and out == ""
    assert "cannot reach the scheduler" in err and len(err.strip().splitlines()) == 1


def test_without_dask_the_error_says_how_to_install_it(paths, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed → ImportError
    result = evaluate_lot(paths, {}, LotRun(dask_scheduler="tcp://127.0.0.1:8786"))
    assert isinstance(result, str) and "pip install -e '.[dask]'" in result


def test_report_of_a_folder_writes_the_lot_page(lot_dir, tmp_path, capsys):
    folder = tmp_path / "lot"
    folder.mkdir()
    for p in lot_dir.iterdir():
        (folder / p.name).write_bytes(p.read_bytes())
    (folder / f"{TRICKY}.csv").write_bytes((lot_dir / "unit-a.csv").read_bytes())
    page_path = tmp_path / "lot.html"
    code, out, err = run_cli(capsys, "report", str(folder), "-o", str(page_path), "--jobs", "2",
                             "--datasheet", "gyro.noise_density_mdps_rthz=28", "--tolerance-pct", "0")
    assert code == 0 and "lot.html" in out and "6 of 7 units evaluated" in out
    assert "7 recordings found" in err
    page = page_path.read_text(encoding="utf-8")
    assert "<script" not in page and not re.search(r'(src|href)="(https?:)?//', page)
    assert "unit&lt;b&gt;&amp;" in page and TRICKY not in page
    assert "gyro noise density (mdps/√Hz)" in page and "angle random walk (°/√h)" in page
    assert page.count('class="pass">PASS') == 4 and page.count('class="fail">FAIL') == 2  # the copy of a passes
    assert "4 / 6" in page and "could not be evaluated" in page and "broken.sfr" in page
    assert page.index("<h2>Units") < page.index("<h2>Pass rates") < page.index("<h2>Spread") < page.index("<h2>Notes")


def test_report_json_prints_rows_and_spread(paths, tmp_path, capsys):
    code, out, err = run_cli(capsys, "report", paths[1], paths[3], "-o", str(tmp_path / "two.html"), "--json",
                             "--jobs", "1")
    assert code == 0 and "wrote" in err
    lot = json.loads(out)
    assert [r["unit"] for r in lot["rows"]] == ["unit-a", "unit-c"] and lot["evaluated"] == 2
    assert lot["spread"]["gyro"]["noise_density_mdps_rthz"]["n"] == [2, 2, 2]
    assert set(lot["rows"][0]) == {"unit", "file", "error", "span_s", "figures", "checks", "notes"}
    start_s, end_s = lot["rows"][0]["span_s"]  # the board lay still throughout: most of the 40 s is evaluated
    assert 0 <= start_s < end_s <= SECONDS and end_s - start_s > 0.5 * SECONDS
    assert "NaN" not in out
    code, _, err = run_cli(capsys, "report", paths[1], paths[3], "-o", "-", "--json")
    assert code == 2 and "stdout" in err


def test_a_single_recording_still_gets_the_single_board_page(paths, tmp_path, capsys):
    page_path = tmp_path / "one.html"
    code, out, _ = run_cli(capsys, "report", paths[1], "-o", str(page_path), "--no-plots")
    page = page_path.read_text(encoding="utf-8")
    assert code == 0 and out.strip() == f"wrote {page_path}"
    assert "Board evaluation: unit-a.csv" in page and "Spread across the units" not in page


@pytest.mark.parametrize("argv, message", [
    (["EMPTY"], "no recordings"),
    (["A", "B", "--part", "nope"], "unknown part"),
    (["A", "B", "--jobs", "0"], "--jobs 0"),
    (["BROKEN", "MISSING"], "none of the 2 units could be evaluated"),
])
def test_a_lot_that_cannot_run_is_a_one_line_error(paths, tmp_path, capsys, argv, message):
    (tmp_path / "empty").mkdir()
    names = {"EMPTY": str(tmp_path / "empty"), "A": paths[1], "B": paths[2], "BROKEN": paths[0],
             "MISSING": str(tmp_path / "missing.csv")}
    code, out, err = run_cli(capsys, "report", *[names.get(a, a) for a in argv], "-o", str(tmp_path / "x.html"))
    assert code == 2 and out == ""
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.html").exists()
