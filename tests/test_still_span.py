"""Still-span detection: only the part of a recording where the board lay still is evaluated as noise.

Synthetic records with a known noise σ and a known "pick-up"; real records whose stillness is known
independently of the detector (IMU-TK's raw gyro counts, BROAD's optical motion capture).
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from studio.analysis.session import SessionArrays
from studio.analysis.span import evaluate_still_span
from studio.analysis.still import StillParams, span_warnings, still_span
from studio.cli import main
from studio.samples import Sample
from studio.sources import write_csv_samples
from tests.rotation_oracle import angle_deg

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
IMU_TK = SHARED / "imu_tk"
BROAD = SHARED / "broad"
RATE_HZ = 100.0
GYRO_SIGMA_DPS = 0.1
ACCEL_SIGMA_G = 0.001
DEFAULTS = StillParams()
NEAR_MOTION_S = DEFAULTS.window_s / 2 + DEFAULTS.trim_s + 2 / RATE_HZ
"""How close to a move a span may end: half a window plus the trim (and a sample of rounding each side)."""


def board(seconds: float, moves: tuple[tuple[float, float], ...], seed: int = 1):
    """t_s, accel_g, gyro_dps of a board lying flat, white noise of known σ, picked up during `moves` (s)."""
    rng = np.random.default_rng(seed)
    n = int(seconds * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    gyro = rng.normal(0.0, GYRO_SIGMA_DPS, (n, 3)) + [0.3, -0.2, 0.1]
    accel = rng.normal(0.0, ACCEL_SIGMA_G, (n, 3)) + [0.0, 0.0, 1.0]
    for a, b in moves:
        inside = (t >= a) & (t < b)
        phase = 2 * np.pi * (t[inside] - a) / (b - a)
        gyro[inside] += 80.0 * np.column_stack([np.sin(phase), np.sin(2 * phase), 0.5 * np.sin(phase)])
        accel[inside] += 0.3 * np.column_stack([np.sin(phase), np.cos(phase) - 1, 0.2 * np.sin(3 * phase)])
    return t, accel, gyro


def session(t, accel, gyro) -> SessionArrays:
    nan = np.full(len(t), np.nan)
    return SessionArrays(t, nan, nan, accel, gyro, np.full((len(t), 3), np.nan), nan, nan)


@pytest.mark.parametrize("moves, expect", [
    (((115.0, 120.0),), (0.0, 115.0)),   # picked up at the end
    (((0.0, 5.0),), (5.0, 119.99)),      # put down at the start
    (((70.0, 75.0),), (0.0, 70.0)),      # moved in the middle: the longer side is kept
])
def test_the_span_leaves_out_the_pick_up_and_the_noise_is_right(moves, expect):
    t, accel, gyro = board(120.0, moves)
    span = still_span(t, accel, gyro)
    assert span.usable, span.reason
    (ma, mb), = moves
    assert not (span.start_s <= mb and span.end_s >= ma), "the span overlaps the move"
    lo, hi = expect
    assert lo <= span.start_s <= lo + (NEAR_MOTION_S if lo > 0 else 0.0)
    assert hi - (NEAR_MOTION_S if hi < 119.99 else 0.0) <= span.end_s <= hi
    assert len(span.moved_s) == 1 and span.moved_s[0][0] <= ma + 0.01 and span.moved_s[0][1] >= mb - 0.02
    assert span.fraction == pytest.approx(span.duration_s / 119.99)
    assert "the board moved at" in span.summary()

    result = evaluate_still_span(session(t, accel, gyro))
    std = np.array([a.std for a in result.evaluation.sensors["gyro"].axes])
    assert std == pytest.approx([GYRO_SIGMA_DPS] * 3, rel=0.04)
    accel_std = np.array([a.std for a in result.evaluation.sensors["accel"].axes])
    assert accel_std == pytest.approx([ACCEL_SIGMA_G] * 3, rel=0.04)
    # without the detection the move dominates: the gyro "noise" is tens of times the injected σ
    assert gyro.std(axis=0).min() > 20 * GYRO_SIGMA_DPS
    assert result.span_s == (span.start_s, span.end_s)
    assert result.notes[0] == span.summary()


def test_a_steady_slow_turn_is_motion_even_with_a_quiet_deviation():
    t, accel, gyro = board(120.0, ())
    turning = (t >= 80.0) & (t < 100.0)
    gyro[turning, 2] += 2.0  # 2 °/s for 20 s: 40° the deviation alone cannot see
    span = still_span(t, accel, gyro)
    assert span.end_s <= 80.0 and span.start_s == 0.0


def test_a_board_that_never_stops_moving_is_refused():
    t = np.arange(6000) / RATE_HZ
    rng = np.random.default_rng(3)
    gyro = 30.0 * np.sin(2 * np.pi * 0.5 * t)[:, None] * [1, 0.5, 0.2] + rng.normal(0, 0.1, (6000, 3))
    span = still_span(t, None, gyro)
    assert not span.usable and "never have been still" in span.reason and "mdps/√Hz" in span.reason
    result = evaluate_still_span(session(t, np.full((6000, 3), np.nan), gyro))
    assert result.evaluation is None and result.error == span.reason


def test_short_still_stretches_between_moves_are_refused_in_plain_words():
    moves = tuple((s, s + 1.0) for s in np.arange(4.0, 60.0, 5.0))
    t, accel, gyro = board(60.0, moves)
    span = still_span(t, accel, gyro)
    assert not span.usable
    assert "never still for 10 s" in span.reason and "longest still span" in span.reason
    assert span.start_s is not None and span.duration_s < 4.0  # the best candidate is still reported


def test_gaps_end_a_span_and_rows_without_time_are_skipped():
    t, accel, gyro = board(120.0, ())
    t = t.copy()
    t[t >= 80.0] += 5.0  # 5 s lost: the board may have moved
    t[100] = np.nan
    span = still_span(t, accel, gyro)
    assert span.end_s < 80.0 and span.start_s == 0.0
    assert any("no board timestamp" in n for n in span.notes)


def test_span_warnings_name_the_figures_a_span_is_too_short_for():
    assert span_warnings(60.0) == ()
    short = " ".join(span_warnings(5.0))
    assert "τ = 1 s" in short and "10 s" in short and "τ = 3 s" in short and "30 s" in short
    mid = span_warnings(20.0)
    assert len(mid) == 1 and "rate random walk" in mid[0] and "30 s" in mid[0]
    assert "bias-instability minimum" in span_warnings(100.0, bias_instability_taus_s=(5.0,))[0]
    assert span_warnings(100.0, bias_instability_taus_s=(1.0,)) == ()
    assert span_warnings(float("nan"))


# ------------------------------------------------------------------------------------ real recordings

@pytest.mark.skipif(not (IMU_TK / "xsens_gyro.mat").exists(), reason="shared IMU-TK data not present")
def test_imu_tk_span_lies_inside_one_static_pose():
    # Plain text despite the name: time s and raw X Y Z counts at ≈100 Hz, static poses between rotations.
    gyro = np.loadtxt(IMU_TK / "xsens_gyro.mat")
    accel = np.loadtxt(IMU_TK / "xsens_acc.mat")
    raw = StillParams(gyro_floor_max_mdps_rthz=None, accel_floor_max_ug_rthz=None)  # counts, not units
    span = still_span(gyro[:, 0], accel[:, 1:], gyro[:, 1:], raw)
    assert span.usable and span.duration_s > 30.0
    seg = gyro[span.start_index:span.stop_index, 1:]
    dt = float(np.median(np.diff(gyro[:, 0])))
    # Independent of the detector: the angle integrated over the span (counts·s) is under 1 % of the
    # largest 5 s turn later in the record, and no 1 s block is much noisier than the span's median block.
    drift = np.abs(np.cumsum(seg - np.median(seg, axis=0), axis=0) * dt).max()
    later = np.cumsum(gyro[span.stop_index:, 1:] - np.median(seg, axis=0), axis=0) * dt
    turn = np.abs(later[500:] - later[:-500]).max()
    assert drift < 0.01 * turn
    blocks = seg[: len(seg) // 100 * 100].reshape(-1, 100, 3).std(axis=1)
    assert (blocks.max(axis=0) < 1.5 * np.median(blocks, axis=0)).all()


def _angle_spread_deg(quat: np.ndarray) -> float:
    """Largest angle between the first finite optical orientation and any other, degrees (NaN skipped)."""
    q = quat[np.isfinite(quat).all(axis=1)]
    return float(angle_deg(q, q[0]).max())


@pytest.mark.skipif(not BROAD.is_dir(), reason="shared BROAD data not present")
@pytest.mark.parametrize("trial", ["01_undisturbed_slow_rotation_A", "08_undisturbed_fast_rotation_with_breaks_A",
                                   "24_disturbed_tapping_A"])
def test_broad_span_is_where_the_optical_truth_did_not_rotate(trial):
    import scipy.io

    d = scipy.io.loadmat(BROAD / f"{trial}.mat")
    fs = float(d["sampling_rate"].squeeze())
    n = len(d["imu_gyr"])
    span = still_span(np.arange(n) / fs, d["imu_acc"] / 9.80665, np.degrees(d["imu_gyr"]))
    assert span.usable and span.duration_s > 15.0
    inside = slice(span.start_index, span.stop_index)
    assert _angle_spread_deg(d["opt_quat"][inside]) < 1.0
    assert not np.asarray(d["movement"]).squeeze().astype(bool)[inside].any()
    assert _angle_spread_deg(d["opt_quat"]) > 30.0  # the trial as a whole did move


# ------------------------------------------------------------------------------------ degenerate input

@pytest.mark.parametrize("case, expect", [
    ("empty", "no samples"),
    ("all nan", "no board timestamps"),
    ("no timestamps", "no board timestamps"),
])
def test_unusable_input_gives_a_reason(case, expect):
    n = 0 if case == "empty" else 500
    t = np.full(n, np.nan)
    values = np.full((n, 3), np.nan) if case == "all nan" else np.zeros((n, 3))
    span = still_span(t, values, values)
    assert not span.usable and expect in span.reason


def test_short_or_unjudgeable_records_are_used_whole_with_a_note():
    t, accel, gyro = board(0.3, ())  # 30 readings: shorter than half the 1 s window
    span = still_span(t, accel, gyro)
    assert span.usable and (span.start_s, span.end_s) == (0.0, t[-1]) and span.judged_by == ()
    assert "not judged" in span.summary() and any("shorter than" in n for n in span.notes)
    nan = np.full((len(t), 3), np.nan)
    only_mag = still_span(t, nan, nan)
    assert only_mag.usable and any("no gyroscope or accelerometer" in n for n in only_mag.notes)
    accel_only = still_span(*board(30.0, ((20.0, 22.0),))[:2], None)
    assert accel_only.judged_by == ("accel",) and accel_only.end_s < 20.0


def test_a_record_without_timestamps_is_placed_by_the_rate():
    t, accel, gyro = board(60.0, ((50.0, 60.0),))
    arrays = session(np.full(len(t), np.nan), accel, gyro)
    result = evaluate_still_span(arrays, rate_hz=RATE_HZ)
    assert result.span_s[0] == 0.0 and 49.0 - NEAR_MOTION_S <= result.span_s[1] < 50.0
    assert len(result.arrays) == pytest.approx(result.span_s[1] * RATE_HZ + 1, abs=1)
    assert evaluate_still_span(arrays).span_s is None  # no rate: nothing placed, `evaluate` says why
    assert "give the sample rate" in evaluate_still_span(arrays, span_s=(0.0, 10.0)).error
    chosen = evaluate_still_span(arrays, rate_hz=RATE_HZ, span_s=(10.0, 20.0))
    assert chosen.span_s == (10.0, 20.0) and len(chosen.arrays) == 1001


values = st.one_of(st.floats(-1e3, 1e3), st.just(float("nan")), st.just(0.0))


@settings(max_examples=60, deadline=None)
@given(n=st.integers(0, 400), data=st.data())
def test_fuzz_never_raises_and_the_span_is_inside_the_record(n, data):
    t = np.cumsum(data.draw(hnp.arrays(float, n, elements=st.floats(0.0, 0.5))))
    t[data.draw(hnp.arrays(bool, n))] = np.nan
    accel = data.draw(hnp.arrays(float, (n, 3), elements=values))
    gyro = data.draw(st.one_of(st.none(), hnp.arrays(float, (n, 3), elements=values)))
    params = StillParams(window_s=data.draw(st.floats(0.05, 3.0)), min_span_s=data.draw(st.floats(0.0, 20.0)))
    span = still_span(t, accel, gyro, params)
    assert span.usable or span.reason
    if span.start_s is not None:
        assert np.nanmin(t) <= span.start_s <= span.end_s <= np.nanmax(t)
        assert 0 <= span.start_index < span.stop_index <= n
        assert 0.0 <= span.fraction <= 1.0 + 1e-12
    assert isinstance(span.summary(), str)


# ------------------------------------------------------------------------------------ the CLI and the page

def write_board_csv(path: Path, seconds: float, moves) -> Path:
    t, accel, gyro = board(seconds, moves)
    samples = [Sample(t_s=float(ti) + 1000.0, accel_g=tuple(a), gyro_dps=tuple(g)) for ti, a, g in zip(t, accel, gyro)]
    with open(path, "w", newline="") as f:
        write_csv_samples(samples, f)
    return path


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def picked_up(tmp_path_factory) -> Path:
    return write_board_csv(tmp_path_factory.mktemp("still") / "picked_up.csv", 90.0, ((80.0, 90.0),))


def test_noise_json_has_the_span_and_the_right_noise(picked_up, capsys):
    code, out, _ = run_cli(capsys, "noise", picked_up, "--json")
    obj = json.loads(out)
    assert code == 0
    start, end = obj["span_s"]  # seconds from the first sample, although board time starts at 1000 s
    assert start == 0.0 and 80.0 - NEAR_MOTION_S <= end < 80.0
    assert obj["gyro"]["std_dps"] == pytest.approx([GYRO_SIGMA_DPS] * 3, rel=0.04)
    assert obj["gyro"]["samples"] == pytest.approx(end * RATE_HZ + 1, abs=1)
    assert any(n.startswith("evaluated the still span 0.0–") and "the board moved at" in n
               for n in obj["timing"]["notes"])


def test_noise_text_says_which_span_and_that_the_board_moved(picked_up, capsys):
    code, out, _ = run_cli(capsys, "noise", picked_up)
    assert code == 0
    line, = [ln for ln in out.splitlines() if "evaluated the still span" in ln]
    assert "(left out)" in line and "of 90.0 s" in line


def test_span_overrides_the_detection_and_says_the_board_moved_within_it(picked_up, capsys):
    code, out, _ = run_cli(capsys, "noise", picked_up, "--json", "--span", "10:30")
    obj = json.loads(out)
    assert code == 0 and obj["span_s"] == pytest.approx([10.0, 30.0])
    assert obj["gyro"]["samples"] == 2001
    code, out, _ = run_cli(capsys, "noise", picked_up, "--json", "--span", "70:90")
    obj = json.loads(out)
    assert any("moved within it" in n for n in obj["timing"]["notes"])
    assert obj["gyro"]["std_dps"][0] > 10 * GYRO_SIGMA_DPS  # the user asked for the motion, and gets it


def test_skip_s_applies_first_and_spans_keep_counting_from_the_first_sample(picked_up, capsys):
    code, out, _ = run_cli(capsys, "noise", picked_up, "--json", "--skip-s", "20")
    start, end = json.loads(out)["span_s"]
    assert code == 0 and start == pytest.approx(20.0) and end < 80.0


@pytest.mark.parametrize("span, message", [
    ("abc", "START:END"), ("10", "START:END"), ("5:nan", "START:END"), ("30:10", "before the end"),
    ("200:300", "holds no samples"),
])
def test_bad_span_values_are_one_line_errors(picked_up, capsys, span, message):
    code, out, err = run_cli(capsys, "noise", picked_up, "--span", span)
    assert code == 2 and out == ""
    assert message in err and f"--span {span}" in err and len(err.strip().splitlines()) == 1


def test_a_board_never_still_long_enough_is_refused(tmp_path, capsys):
    path = write_board_csv(tmp_path / "fidget.csv", 40.0, tuple((s, s + 1.0) for s in np.arange(4.0, 40.0, 5.0)))
    for command in (["noise", path], ["report", path, "-o", tmp_path / "r.html", "--no-plots"]):
        code, out, err = run_cli(capsys, *command)
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
        assert "never still for 10 s" in err and "--span" in err
    assert not (tmp_path / "r.html").exists()


def test_report_names_the_span(picked_up, tmp_path, capsys):
    page = tmp_path / "r.html"
    code, _, _ = run_cli(capsys, "report", picked_up, "-o", page, "--no-plots")
    assert code == 0 and "evaluated the still span 0.0–" in page.read_text(encoding="utf-8")


class FakeGui:
    """Just enough of viser's GUI API for `EvaluateTab` (handles keep what the tab writes to them)."""

    def add_folder(self, *_a, **_k):
        return contextlib.nullcontext()

    def add_button(self, *_a, **_k):
        return SimpleNamespace(on_click=lambda _f: None)

    def add_html(self, content):
        return SimpleNamespace(content=content)

    def add_markdown(self, content):
        return SimpleNamespace(content=content)

    def add_uplot(self, data, **_k):
        return SimpleNamespace(data=data)


@pytest.mark.parametrize("moves, shown", [
    (((50.0, 60.0),), "the board moved at"),
    (tuple((s, s + 1.0) for s in np.arange(4.0, 60.0, 5.0)), "Not evaluated: the board moved"),
])
def test_the_page_evaluates_the_still_span_and_says_so(moves, shown):
    from web.evaluate import EvaluateTab

    t, accel, gyro = board(60.0, moves)
    tab = EvaluateTab(FakeGui(), SimpleNamespace(history=lambda last=None: session(t + 5.0, accel, gyro)))
    tab.analyse()
    assert shown in tab.figures.content
    if "Not evaluated" in shown:
        assert len(tab.allan.data[0]) == 2  # the placeholder curve stays
    else:
        assert "evaluated the still span 0.0–" in tab.figures.content and "gyro noise" in tab.figures.content
        assert len(tab.allan.data[0]) > 2


def test_page_text_is_escaped():
    from web.evaluate import evaluation_html
    from studio.analysis.span import SpanEvaluation

    page = evaluation_html(SpanEvaluation(None, session(*board(1.0, ()) ), None, None, error="<b>x</b>"))
    assert "<b>x</b>" not in page and "&lt;b&gt;x&lt;/b&gt;" in page
