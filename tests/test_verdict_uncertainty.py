"""Datasheet verdicts that account for uncertainty (issue 27, item 3): a figure whose interval straddles its
limit is inconclusive (needs a longer record), with the record length that would decide it; a simulated
part built exactly at its datasheet values never FAILs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from studio.analysis.datasheets import DatasheetFigure, compare, part_figures
from studio.analysis.session import SessionArrays, evaluate
from studio.simulator.board import BoardParams, SimBoard
from studio.simulator.sensors import SensorModelParams

AT_LIMITS = SensorModelParams(accel_noise_ug_rthz=126.0, gyro_noise_mdps_rthz=25.0, mag_noise_nt_rthz=100.0,
                              gyro_bias_dps=(3.0, -3.0, 3.0))
"""FXOS8700 + FXAS21002 at their datasheet figures: noise densities on the limits, offsets at ±3 °/s."""


def still_board(seconds: float, seed: int, sensors: SensorModelParams = AT_LIMITS) -> SessionArrays:
    board = SimBoard(BoardParams(profile="still", seed=seed, rate_hz=100.0, sensors=sensors))
    readings = board.readings(board.duration_samples(seconds))
    n = len(readings)
    nan = np.full(n, np.nan)
    col = lambda name: np.array([getattr(r, name) for r in readings], dtype=float)  # noqa: E731
    return SessionArrays(col("t_s"), nan, nan, col("accel_g"), col("gyro_dps"), col("mag_ut"), nan, nan)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_part_built_at_its_datasheet_values_never_fails(seed):
    figures, _, _ = part_figures(["fxos8700", "fxas21002"])
    ev = evaluate(still_board(30.0, seed), figures)
    verdicts = {c.key: c.verdict for c in ev.checks}
    assert set(verdicts) == {f.key for f in figures} and "fail" not in verdicts.values(), verdicts
    assert "inconclusive" in verdicts.values()
    for c in ev.checks:
        if c.verdict == "inconclusive":
            assert c.needed_s is not None and c.needed_s > c.record_s  # a longer record would decide it
            lo, hi = max((iv for iv in c.intervals if iv is not None), key=lambda iv: iv[1])
            assert lo <= c.limit <= hi


def test_the_plain_comparison_would_have_failed_such_a_part():
    # What the verdicts replace: the value alone, against the limit, fails about half of these checks.
    figures, _, _ = part_figures(["fxos8700", "fxas21002"])
    passed = [c.passed for seed in (1, 2, 3) for c in evaluate(still_board(30.0, seed), figures).checks]
    assert passed.count(False) >= 2


def test_clear_cases_are_decided_and_the_length_needed_shrinks_with_the_gap():
    figure = DatasheetFigure("gyro.noise_density_mdps_rthz", 25.0, "user")
    obj = {"gyro": {"noise_density_mdps_rthz": [24.0, 24.5, 20.0]}}
    ivs = {"gyro.noise_density_mdps_rthz": ((23.0, 25.0), (23.5, 25.5), (19.0, 21.0))}
    (c,) = compare(obj, [figure], intervals=ivs, record_s=60.0)
    assert c.verdict == "inconclusive" and c.passed is True
    # axis y: 24.5 with a log half-width ln(25.5/24.5) decides at 25 once it shrinks below ln(25/24.5)
    expect = 60.0 * (math.log(25.5 / 24.5) / math.log(25.0 / 24.5)) ** 2
    assert c.needed_s == pytest.approx(expect)
    (fail,) = compare({"gyro": {"noise_density_mdps_rthz": [30.0, 20.0, 20.0]}}, [figure],
                      intervals={"gyro.noise_density_mdps_rthz": ((28.0, 32.0), None, None)}, record_s=60.0)
    assert fail.verdict == "fail" and fail.needed_s is None
    (ok,) = compare({"gyro": {"noise_density_mdps_rthz": [20.0, 20.0, 20.0]}}, [figure],
                    intervals={"gyro.noise_density_mdps_rthz": ((19.0, 21.0),) * 3}, record_s=60.0)
    assert ok.verdict == "pass"
    # a mean straddles in |value|: −2.9 ± 0.2 against ±3 °/s, decided linearly
    mean = DatasheetFigure("gyro.mean_dps", 3.0, "user")
    (m,) = compare({"gyro": {"mean_dps": [-2.9, 0.0, 0.0]}}, [mean],
                   intervals={"gyro.mean_dps": ((-3.1, -2.7), (-0.1, 0.1), (-0.1, 0.1))}, record_s=100.0)
    assert m.verdict == "inconclusive" and m.needed_s == pytest.approx(100.0 * (0.2 / 0.1) ** 2)


def test_the_json_check_carries_the_verdict_fields(tmp_path, capsys):
    import json

    from tests.test_noise_cli import run_cli, write_recording

    path = tmp_path / "still.sfr"
    write_recording(path, 12.0, seed=8)
    code, out, _ = run_cli(capsys, "noise", str(path), "--json", "--part", "fxas21002")
    checks = {c["key"]: c for c in json.loads(out)["gyro"]["checks"]}
    assert code == 0
    for c in checks.values():
        assert c["verdict"] in ("pass", "fail", "inconclusive") and c["confidence"] == 0.99
        assert len(c["intervals"]) == 3 and c["record_s"] == pytest.approx(12.0, abs=0.1)
