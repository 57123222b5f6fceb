"""Controls that can act and say errors in words, a replay you can steer, a status line of fixed height (#29)."""

from __future__ import annotations

import time
from dataclasses import replace

import pytest

from studio.device import Device
from studio.pipeline import Command, Pipeline
from studio.pipeline.notices import Notice
from studio.pipeline.windows import RateMeter
from studio.transports.replay import SEEK_LEAD_S, ReplayTransport
from tests.test_replay import _record
from tests.waiting import wait_until
from web.status import STATUS_LINES, status_html, status_level


def test_a_gap_longer_than_the_window_starts_the_rate_and_jitter_again():
    """A reconnect or a restarted session leaves a gap in the board clock: it is not a 35 s period."""
    meter = RateMeter(window_s=2.0)
    for i in range(300):
        meter.tick(host_t_s=i * 0.01, board_t_s=i * 0.01)
    for i in range(150):  # the same clock, 35.6 s later
        meter.tick(host_t_s=40.0 + i * 0.01, board_t_s=38.6 + i * 0.01)
    jitter = meter.jitter()
    assert jitter["period_max_ms"] == pytest.approx(10.0, abs=0.01) and jitter["period_std_ms"] < 0.01
    assert meter.rate_hz() == pytest.approx(100.0, rel=1e-6)


def test_a_failed_command_is_said_once_in_words_and_no_internal_name_sticks(tmp_path):
    snap = replace(Pipeline().snapshot(), status="streaming from sim://", device_url="sim://",
                   last_error="mag_accept: there is no valid magnetic calibration to accept yet",
                   notices=(Notice(1, "error", "Could not accept the magnetic calibration: there is none yet",
                                   time.monotonic()),))
    line = status_html(snap)
    assert "Could not accept the magnetic calibration" in line
    assert "mag_accept" not in line and "last error" not in line
    later = status_html(snap, now_s=time.monotonic() + 60)  # the notice has had its time
    assert "Could not accept" not in later and "mag_accept" not in later
    assert f"height:{1.35 * STATUS_LINES:.2f}em;overflow:hidden" in line  # fixed, whatever it says


def _waiting_replay(path, seconds: float) -> Pipeline:
    """A pipeline replaying a recording of `seconds` made at `path`, waiting at 0 for a page."""
    _record(path, seconds)
    pipe = Pipeline(opener=lambda u, d: Device.open(u, d))
    pipe.start(f"replay://{path}?speed=1&wait=page&hold=1")
    assert wait_until(lambda: pipe.snapshot().replay is not None, 60)
    return pipe


def test_the_status_names_a_replay_by_its_file_not_its_url(tmp_path):
    pipe = _waiting_replay(tmp_path / "bench run.sfr", 2.0)
    try:
        pipe.post(Command("replay_play"))
        assert wait_until(lambda: pipe.snapshot().status.startswith("streaming"), 60)
        _level, text = status_level(pipe.snapshot())
        assert "bench run.sfr" in text and "?speed" not in text and "wait=page" not in text, text
    finally:
        pipe.stop()


def test_a_seek_while_paused_plays_its_lead_in_and_stays_paused(tmp_path):
    path = tmp_path / "r.sfr"
    _record(path, 6.0)
    transport = ReplayTransport(f"replay://{path}?speed=1&hold=1&wait=page")
    assert transport.paused and transport.read(4096, 0.01) == b""  # waiting at 0: nothing is played
    transport.seek_s(3.0)
    assert transport.paused and transport.position_s == pytest.approx(3.0, abs=0.011)
    played = b""
    while chunk := transport.read(4096, 0.01):
        played += chunk
    assert transport.paused and transport.position_s == pytest.approx(3.0, abs=0.011)
    # the lead-in is the data recorded over the SEEK_LEAD_S before the position sought (10 ms reads)
    records = transport._records
    target_s = next(r.host_t_s for r in records if r.host_t_s - records[0].host_t_s >= 3.0 - 1e-6)
    lead = [r.payload for r in records if target_s - SEEK_LEAD_S - 1e-6 <= r.host_t_s < target_s - 1e-6]
    assert played == b"".join(lead) and abs(len(lead) - 100) <= 1


def test_a_paused_replay_shows_the_pose_of_the_moment_sought(tmp_path):
    pipe = _waiting_replay(tmp_path / "r.sfr", 6.0)
    try:
        pipe.post(Command("replay_seek", {"at_s": 4.0}))
        assert wait_until(lambda: pipe.snapshot().algorithm in pipe.snapshot().orientations, 60), "No pose yet"
        snap = pipe.snapshot()
        assert snap.replay["paused"] and snap.replay["position_s"] == pytest.approx(4.0, abs=0.011)
        # the lead-in's second of samples (100 Hz) is fused, and then nothing more: still paused; the chart
        # begins at the position sought
        assert wait_until(lambda: pipe.snapshot().samples_total >= 99, 60)
        time.sleep(0.5)
        snap = pipe.snapshot()
        assert 99 <= snap.samples_total <= 101 and snap.replay["paused"] and len(snap.chart) <= 2
    finally:
        pipe.stop()
