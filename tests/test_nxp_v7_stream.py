"""NXP V7 live: the streaming estimator fed sample by sample gives the batch path's quaternions; the NXP names reach the live pipeline."""

from __future__ import annotations

import gzip
import math

import numpy as np
import pytest

from studio.calibration.formats import load_calibration_file
from studio.fusion import LIVE_ALGORITHMS, NXP_ALGORITHMS, canonical_algorithm, make_estimator
from studio.fusion.nxp_v7 import run_nxp_v7
from studio.fusion.nxp_v7.stream import RATE_SAMPLES, NxpV7Estimator, NxpV7Set
from studio.fusion.nxp_v7.table import sample_rate_hz, stored_calibration
from studio.samples import Sample
from tests.test_nxp_v7_fidelity import DATA


@pytest.fixture(scope="module")
def tumble():
    """tumble_1's rows (t, accel, gyro, mag) and its fixed calibration as NXP's stored one."""
    with gzip.open(DATA / "inputs" / "tumble_1.csv.gz", "rt") as f:
        rows = np.loadtxt(f, delimiter=",", skiprows=1)
    cal = stored_calibration(load_calibration_file(str(DATA / "cal" / "tumble_1.cal.json")).calibration)
    return rows[:, 0], rows[:, 1:4], rows[:, 4:7], rows[:, 7:10], cal


def _stream(est, t, acc, gyr, mag, start=0):
    """Every row's quaternion, angles and offset from `update` (NaN where it answered None)."""
    q = np.full((len(t), 4), np.nan)
    ang = np.full((len(t), 4), np.nan)
    off = np.full((len(t), 3), np.nan)
    for i in range(len(t)):
        o = est.update(Sample(t_s=float(t[i]), accel_g=tuple(acc[i]), gyro_dps=tuple(gyr[i]), mag_ut=tuple(mag[i])))
        if o is None:
            continue
        assert o.t_s == t[i] and o.algorithm == est.name and o.frame == est.frame
        q[i] = o.quat_wxyz
        ang[i] = (o.roll_deg, o.pitch_deg, o.yaw_deg, o.compass_deg)
        if o.gyro_offset_dps is not None:
            off[i] = o.gyro_offset_dps
    return q, ang, off


@pytest.mark.parametrize("mode", ["fixed", "live"])
@pytest.mark.parametrize("code", list(NXP_ALGORITHMS))
def test_streaming_gives_the_batch_quaternions_sample_by_sample(tumble, code, mode):
    t, acc, gyr, mag, cal = tumble
    cal = cal if mode == "fixed" else None
    rate = sample_rate_hz(t)
    batch = run_nxp_v7(code, rate, acc, gyr, mag, "Android", cal)
    est = make_estimator(code, "Android", rate_hz=rate, calibration=cal)
    assert isinstance(est, NxpV7Estimator) and est.oversample == batch.oversample == 5
    q, ang, off = _stream(est, t, acc, gyr, mag)
    # one output per input from the first closed step on, none before (as the batch's empty rows)
    assert np.array_equal(np.isnan(q[:, 0]), np.isnan(batch.quat_wxyz[:, 0]))
    assert np.isnan(q[:4, 0]).all() and np.isfinite(q[4:, 0]).all()
    assert np.allclose(q[4:], batch.quat_wxyz[4:], rtol=0, atol=1e-7)
    assert np.allclose(ang[4:], batch.angles_deg[4:], rtol=0, atol=1e-6)
    if batch.gyro_offset_dps is not None:
        assert np.allclose(off[4:], batch.gyro_offset_dps[4:], rtol=0, atol=1e-7)
    if mode == "live" and code in ("Q9", "Q6MA", "Q3M"):  # the live calibration ran, step for step
        assert len(batch.magcal_events) >= 2
        assert [(e.step, e.model, e.accepted) for e in est.magcal_events] == \
               [(e.step, e.model, e.accepted) for e in batch.magcal_events]
        assert np.allclose([e.hard_iron_ut for e in est.magcal_events],
                           [e.hard_iron_ut for e in batch.magcal_events], atol=1e-6)
    # reset starts the same run again
    est.reset()
    q2, _, _ = _stream(est, t[:200], acc[:200], gyr[:200], mag[:200])
    assert np.allclose(q2[4:], batch.quat_wxyz[4:200], rtol=0, atol=1e-7)


def test_without_a_rate_it_measures_one_and_then_matches_the_batch(tumble):
    t, acc, gyr, mag, cal = tumble
    n = 3000
    batch = run_nxp_v7("Q9", sample_rate_hz(t), acc[:n], gyr[:n], mag[:n], "NED", cal)
    est = NxpV7Estimator("Q9", "NED", calibration=cal)
    q, _, _ = _stream(est, t[:n], acc[:n], gyr[:n], mag[:n])
    assert np.isnan(q[:RATE_SAMPLES - 1, 0]).all()  # the first samples wait for the rate
    assert est.oversample == 5
    assert np.allclose(q[RATE_SAMPLES - 1:], batch.quat_wxyz[RATE_SAMPLES - 1:], rtol=0, atol=1e-7)


def test_the_pipeline_hook_reads_the_raw_field_and_the_calibration_in_use(tumble):
    """update_live: the page's calibration is NXP's stored one (applied by NXP's data path to the raw field)."""
    from studio.calibration.magnetic import MagCalibration

    t, acc, gyr, mag, cal = tumble
    n = 1500
    page_cal = MagCalibration(model=10, hard_iron_ut=cal.hard_iron_ut, soft_iron_inv=cal.soft_iron_inv,
                              field_ut=cal.field_ut, fit_error_pct=1.0)
    batch = run_nxp_v7("Q9", 200.0, acc[:n], gyr[:n], mag[:n], "Android", cal)
    est = make_estimator("Q9", "Android", rate_hz=200.0)
    last = None
    for i in range(n):
        raw = Sample(t_s=float(t[i]), accel_g=tuple(acc[i]), gyro_dps=tuple(gyr[i]), mag_ut=tuple(mag[i]))
        calibrated = Sample(t_s=raw.t_s, accel_g=raw.accel_g, gyro_dps=raw.gyro_dps,
                            mag_ut=page_cal.apply(raw.mag_ut))
        last = est.update_live(calibrated, raw, page_cal)
    assert np.allclose(last.quat_wxyz, batch.quat_wxyz[n - 1], rtol=0, atol=1e-7)
    assert last.mag_status is not None and not last.mag_status.disturbed
    assert last.mag_status.reference_field_ut == pytest.approx(cal.field_ut, rel=1e-6)
    # a studio filter's hook is its update on the calibrated sample
    k9 = make_estimator("kalman9", "Android")
    assert k9.update_live(calibrated, raw, page_cal) == make_estimator("kalman9", "Android").update(calibrated)


def test_nxp_names_are_nxps_own_estimators_in_the_live_set():
    for name, code in (("Q9", "Q9"), ("9dof_gby_kalman", "Q9"), ("q6ag", "Q6AG"), ("3DOF_B_BASIC", "Q3M")):
        assert canonical_algorithm(name) == code
        est = make_estimator(name, "Win8")
        assert isinstance(est, NxpV7Estimator) and est.name == code and est.frame == "Win8"
    assert set(NXP_ALGORITHMS) <= set(LIVE_ALGORITHMS) and "kalman9" in LIVE_ALGORITHMS
    assert not math.isnan(sample_rate_hz(np.arange(20) * 0.01))
    with pytest.raises(ValueError, match="unknown NXP algorithm"):
        NxpV7Estimator("Q7")


def _board_vs_q9(url: str, tmp_path, seconds: int = 4):
    """The Compare table's Q9 row beside the board's own quaternion (selected), after `seconds` of an NXP board."""
    from studio.device import Device
    from studio.pipeline import BOARD_FUSION, Pipeline, PipelineParams
    from tests.waiting import wait_until
    from web.compare import compare_rows

    pipe = Pipeline(PipelineParams(calibration_dir=str(tmp_path)), algorithm="Q9",
                    opener=lambda u, d: Device.open(u, d))
    pipe.start(url)
    try:
        assert wait_until(lambda: pipe.snapshot().samples_total > 40 * seconds, 90)
        snap = pipe.snapshot()
        assert snap.algorithm == "Q9" and {BOARD_FUSION, "Q9", "kalman9"} <= set(snap.orientations)
        board, ours = snap.orientations[BOARD_FUSION], snap.orientations["Q9"]
        assert board.t_s == ours.t_s  # the same sample: the board's quaternion and the studio's run on it
        rows = compare_rows(snap.orientations, BOARD_FUSION, ["Q9", "kalman9"])
        assert [r.name for r in rows] == [BOARD_FUSION, "Q9", "kalman9"]
        return {r.name: r.difference_deg for r in rows}
    finally:
        pipe.stop()


def test_an_nxp_board_running_nxps_library_matches_the_studios_nxp_v7_q9(tmp_path):
    """A tumbling board whose firmware is NXP V7 (fusion=nxp_v7) agrees with the studio's NXP V7 Q9 run on the
    samples it sent, to the wire's quantisation (the gyro travels at 20 counts per °/s, NXP fuses 16).

    At 40 Hz the board sends every reading it fused (N = 1 on both sides); a faster board fuses readings it
    never sends, which no host can reproduce."""
    diff = _board_vs_q9("sim://?dialect=nxp&profile=tumble&seed=3&speed=2&rate=40&fusion=nxp_v7", tmp_path)
    assert diff["Q9"] < 0.25, diff


def test_the_simulated_board_fuses_with_the_studios_filter_unless_told_nxp_v7():
    from studio.simulator.emulate_nxp import NxpBoardParams, NxpEmulator
    from studio.transports.base import TransportError
    from studio.transports.sim import SimTransport

    assert type(NxpEmulator()._estimator).__name__ == "Kalman9"
    assert isinstance(NxpEmulator(NxpBoardParams(fusion="nxp_v7"))._estimator, NxpV7Estimator)
    assert SimTransport("sim://?dialect=nxp&fusion=nxp_v7").emulator.params.fusion == "nxp_v7"
    with pytest.raises(TransportError, match="dialect=nxp"):
        SimTransport("sim://?fusion=nxp_v7")
    with pytest.raises(TransportError, match="unknown board fusion"):
        SimTransport("sim://?dialect=nxp&fusion=madgwick")


def test_the_shared_set_gives_each_algorithm_what_its_own_estimator_gives(tumble):
    """NxpV7Set (one data path and live calibration for all six, what the live pipeline runs) answers every
    sample as six separate estimators do, field for field: through NXP's live calibration, a stored one
    coming and going, non-finite readings dropped, and a reset; and it costs about one engine, not six."""
    import time

    from studio.calibration.magnetic import MagCalibration
    from studio.fusion.nxp_v7.stream import NxpV7Set

    t, acc, gyr, mag, cal = tumble
    n = 4600  # NXP's live calibration's first solver finishes at sample 3435
    page_cal = MagCalibration(model=10, hard_iron_ut=cal.hard_iron_ut, soft_iron_inv=cal.soft_iron_inv,
                              field_ut=cal.field_ut, fit_error_pct=1.0)
    codes = tuple(NXP_ALGORITHMS)
    shared = NxpV7Set("Win8", codes)
    own = {code: NxpV7Estimator(code, "Win8") for code in codes}
    spent = {"shared": 0.0, "own": 0.0}
    events = 0
    for i in range(n):
        m = tuple(mag[i]) if i % 401 != 9 else (math.nan, 0.0, 0.0)
        raw = Sample(t_s=float(t[i]), accel_g=tuple(acc[i]), gyro_dps=tuple(gyr[i]), mag_ut=m)
        magnetic = page_cal if 3600 <= i < 4000 else None  # a stored calibration for a while, then NXP's own again
        if i == 4300:
            shared.reset()
            for e in own.values():
                e.reset()
        t0 = time.process_time()
        got = shared.update_live(raw, raw, magnetic)
        t1 = time.process_time()
        want = {code: o for code, e in own.items() if (o := e.update_live(raw, raw, magnetic)) is not None}
        spent["shared"] += t1 - t0
        spent["own"] += time.process_time() - t1
        assert repr(got) == repr(want), i  # repr: the same digits, NaN fields included
        events = max(events, len(own["Q9"].magcal_events))
    assert set(got) == set(codes) and events >= 1  # every algorithm answered; NXP's live calibration ran
    assert shared.estimators["Q9"].magcal_events == own["Q9"].magcal_events
    assert all(e.dropped == own["Q9"].dropped for e in shared.estimators.values()) and own["Q9"].dropped["mag"] > 0
    with pytest.raises(RuntimeError, match="shares its data path"):
        shared.estimators["Q9"].update(raw)
    # the six on their own run six data paths and three live calibrations: the shared set far fewer
    assert spent["shared"] < 0.6 * spent["own"], spent


def test_nxp_joins_the_live_bank_once_its_kernels_are_compiled_and_the_first_pose_does_not_wait(monkeypatch):
    """A fresh install compiled NXP's numba kernels on the reader thread at the first fusion step, so the
    studio's first poses froze for the compile (15 s to minutes). The pipeline compiles them on a thread of
    its own: until they are ready the other algorithms stream, then NXP's start from power-on."""
    import threading

    import studio.fusion.nxp_v7.stream as stream
    from studio.device import Device
    from studio.pipeline import Pipeline
    from tests.waiting import wait_until

    compiling, release = threading.Event(), threading.Event()
    real = stream.compile_kernels

    def slow_compile(frame: str = "NED") -> None:
        compiling.set()
        assert threading.current_thread().name != "studio-reader"
        release.wait(60)
        real(frame)

    monkeypatch.setattr(stream, "compile_kernels", slow_compile, raising=False)
    pipe = Pipeline(opener=lambda u, d: Device.open(u, d))
    pipe.start("sim://?seed=2")
    try:
        assert wait_until(compiling.is_set, 60)
        assert wait_until(lambda: pipe.snapshot().samples_total > 150, 60)  # streaming while it compiles
        snap = pipe.snapshot()
        assert "kalman9" in snap.orientations and not set(NXP_ALGORITHMS) & set(snap.orientations)
        joined_at = snap.samples_total
        release.set()
        assert wait_until(lambda: set(NXP_ALGORITHMS) <= set(pipe.snapshot().orientations), 60)
        assert pipe.snapshot().samples_total > joined_at
    finally:
        release.set()
        pipe.stop()


def test_a_bank_whose_nxp_kernels_are_not_ready_runs_the_others_and_nxp_joins_from_power_on():
    from studio.pipeline.estimators import EstimatorBank

    ready = {"now": False}
    bank = EstimatorBank("NED", lambda: ready["now"])
    fresh = NxpV7Set("NED")  # the oracle: NXP's set fed every sample from power-on, as NXP's firmware is
    samples = [Sample(t_s=i * 0.01, accel_g=(0.0, 0.0, 1.0), gyro_dps=(2.0, 0.0, 0.5), mag_ut=(25.0, 5.0, -40.0))
               for i in range(200)]
    for s in samples[:80]:
        out = bank.update(s, s, None, False)
        assert "kalman9" in out or s.t_s < 0.05
        assert not set(NXP_ALGORITHMS) & set(out)
        fresh.update_live(s, s, None)
    ready["now"] = True
    for s in samples[80:]:
        out = bank.update(s, s, None, False)
        expected = fresh.update_live(s, s, None)
        assert set(expected) <= set(out)
        for code, o in expected.items():
            assert np.array_equal(out[code].quat_wxyz, o.quat_wxyz), code
    assert set(NXP_ALGORITHMS) <= set(out)


def test_an_nxp_board_matches_q9_when_the_kernels_were_ready_only_after_its_first_second(tmp_path, monkeypatch):
    """Under load the compile thread finished after the first samples, NXP's six joined there, and Q9 was
    21.9° from the board's own NXP V7 (CI): the samples they missed are fed to them when they join."""
    import time

    import studio.fusion.nxp_v7.stream as stream

    real = stream.compile_kernels

    def late(frame: str = "NED") -> None:
        time.sleep(1.0)
        real(frame)

    monkeypatch.setattr(stream, "compile_kernels", late, raising=False)
    diff = _board_vs_q9("sim://?dialect=nxp&profile=tumble&seed=3&speed=2&rate=40&fusion=nxp_v7", tmp_path)
    assert diff["Q9"] < 0.25, diff


def test_with_q9_selected_the_readout_says_nxps_code_is_compiling_until_it_joins(tmp_path, monkeypatch):
    """On a fresh install the kernels compile for up to minutes: with Q9 selected the readout said only
    "No pose yet: streaming"; it says why, the studio's own algorithms meanwhile run, and Q9 follows."""
    import threading

    import studio.fusion.nxp_v7.stream as stream
    from studio.device import Device
    from studio.pipeline import Pipeline, PipelineParams
    from tests.waiting import wait_until
    from web.readout import readout_values

    compiled = threading.Event()
    real = stream.compile_kernels

    def held(frame: str = "NED") -> None:
        compiled.wait(60)
        real(frame)

    monkeypatch.setattr(stream, "compile_kernels", held, raising=False)
    pipe = Pipeline(PipelineParams(calibration_dir=str(tmp_path)), algorithm="Q9",
                    opener=lambda u, d: Device.open(u, d))
    pipe.start("sim://?profile=tumble&seed=3&speed=2")
    try:
        assert wait_until(lambda: "kalman9" in pipe.snapshot().orientations, 60)
        snap = pipe.snapshot()
        assert snap.nxp_compiling and "Q9" not in snap.orientations
        values = readout_values(snap)
        assert values.yaw_deg is None and "compiled" in values.waiting and "Q9" in values.waiting, values.waiting
        compiled.set()
        assert wait_until(lambda: "Q9" in pipe.snapshot().orientations, 60)
        snap = pipe.snapshot()
        assert not snap.nxp_compiling and readout_values(snap).yaw_deg is not None
    finally:
        compiled.set()
        pipe.stop()
