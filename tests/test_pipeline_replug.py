"""A serial board unplugged and plugged back at the same path, over real ptys: the status and the link's
rates say what happens (gone: no rate; back: streaming again at once, the rates recovered within their window)."""

from __future__ import annotations

from pathlib import Path

import pytest

from studio.pipeline import Pipeline, PipelineParams
from tests.test_pty_roundtrip import Bridged
from tests.waiting import wait_until

RATE_HZ = 100.0
DEADLINE_S = 20.0
"""Generous: the test machine is shared and loaded; each wait ends as soon as its condition holds."""


def _plug(tmp_path: Path, seed: int) -> Bridged:
    """A simulated 100 Hz board pumped onto a new pty behind the same path; `close()` unplugs it (the node goes)."""
    return Bridged(tmp_path, f"sim://?profile=tumble&seed={seed}&rate={RATE_HZ:g}")


def _streaming_at_rate(pipe: Pipeline) -> bool:
    snap = pipe.snapshot()
    return (snap.status.startswith("streaming") and snap.rate_hz == pytest.approx(RATE_HZ, rel=0.2)
            and snap.link.get("bytes_per_s", 0) > 0 and snap.link.get("messages_per_s", 0) > 0)


def _shows_no_data(snap) -> bool:
    return snap.rate_hz == 0 and snap.link.get("bytes_per_s") == 0 and snap.link.get("messages_per_s") == 0


def test_a_board_back_at_the_same_path_streams_again_and_its_rates_show_the_gap(tmp_path):
    board = _plug(tmp_path, seed=3)
    url = f"serial://{board.bridge.link}?baud=115200"
    pipe = Pipeline(PipelineParams())  # the studio's own reconnect delays
    pipe.start(url, "native")
    try:
        assert wait_until(lambda: _streaming_at_rate(pipe), DEADLINE_S), pipe.snapshot()

        board.close()
        assert wait_until(lambda: pipe.snapshot().link.get("reconnects", 0) >= 1, DEADLINE_S)
        gone = pipe.snapshot()
        before = gone.samples_total  # the old link's backlog is handled before it is declared lost
        assert not gone.status.startswith("streaming"), gone.status
        assert _shows_no_data(gone), (gone.rate_hz, gone.link)
        # a reopen attempt fails while the node is gone: the rates still show nothing arriving
        assert wait_until(lambda: pipe.snapshot().status.startswith("cannot open"), DEADLINE_S), pipe.snapshot().status
        retrying = pipe.snapshot()
        assert _shows_no_data(retrying), (retrying.rate_hz, retrying.link)

        board = _plug(tmp_path, seed=4)  # the board comes back (rebooted: its clock starts again)
        assert wait_until(lambda: pipe.snapshot().samples_total > before, DEADLINE_S)
        back = pipe.snapshot()
        assert back.status == f"streaming from {url}", back.status  # on the first sample, as on first connect
        # the rates recover within their window (~2 s) of the first sample after the replug
        assert wait_until(lambda: _streaming_at_rate(pipe), DEADLINE_S), (pipe.snapshot().rate_hz, pipe.snapshot().link)
    finally:
        pipe.stop()
        board.close()


def test_the_rate_follows_a_board_clock_that_starts_again():
    """A rebooted board (or a replay's decoder after a seek) counts from 0 again: the rate is measured on
    the new clock within its window, not held at 0 until the new clock passes the old one."""
    from studio.pipeline.windows import RateMeter

    meter = RateMeter(window_s=2.0)
    for i in range(5000):  # 50 s at 100 Hz
        meter.tick(host_t_s=1000.0 + i * 0.01, board_t_s=i * 0.01)
    assert meter.rate_hz() == pytest.approx(100.0, rel=1e-6)
    for i in range(100):  # 1 s at 50 Hz on a clock from 0
        meter.tick(host_t_s=1060.0 + i * 0.02, board_t_s=i * 0.02)
    assert meter.rate_hz() == pytest.approx(50.0, rel=1e-6)
