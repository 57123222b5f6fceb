"""A serial board unplugged and plugged back at the same path, over real ptys: the status and the link's
rates say what happens (gone: no rate; back: streaming again at once, the rates recovered within their window)."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

from studio.pipeline import Pipeline, PipelineParams
from studio.simulator.pty_bridge import PtyBridge
from studio.transports.sim import SimTransport
from tests.waiting import wait_until

RATE_HZ = 100.0
DEADLINE_S = 20.0
"""Generous: the test machine is shared and loaded; each wait ends as soon as its condition holds."""


class PluggedBoard:
    """A simulated 100 Hz board pumped onto a new pty behind `link` until `unplug()` (the node goes away)."""

    def __init__(self, link: Path, seed: int) -> None:
        self.bridge = PtyBridge(SimTransport(f"sim://?profile=tumble&seed={seed}&rate={RATE_HZ:g}"), link)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._pump, daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        while not self._stop.is_set():
            self.bridge.pump(0.005)

    def unplug(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.bridge.close()


def _streaming_at_rate(pipe: Pipeline) -> bool:
    snap = pipe.snapshot()
    return (snap.status.startswith("streaming") and snap.rate_hz == pytest.approx(RATE_HZ, rel=0.2)
            and snap.link.get("bytes_per_s", 0) > 0 and snap.link.get("messages_per_s", 0) > 0)


def _shows_no_data(snap) -> bool:
    return snap.rate_hz == 0 and snap.link.get("bytes_per_s") == 0 and snap.link.get("messages_per_s") == 0


def test_a_board_back_at_the_same_path_streams_again_and_its_rates_show_the_gap(tmp_path):
    link = tmp_path / "ttyACM_board"
    url = f"serial://{link}?baud=115200"
    board = PluggedBoard(link, seed=3)
    pipe = Pipeline(PipelineParams())  # the studio's own reconnect delays
    pipe.start(url, "native")
    try:
        assert wait_until(lambda: _streaming_at_rate(pipe), DEADLINE_S), pipe.snapshot()

        board.unplug()
        assert wait_until(lambda: pipe.snapshot().link.get("reconnects", 0) >= 1, DEADLINE_S)
        gone = pipe.snapshot()
        before = gone.samples_total  # the old link's backlog is handled before it is declared lost
        assert not gone.status.startswith("streaming"), gone.status
        assert _shows_no_data(gone), (gone.rate_hz, gone.link)
        # a reopen attempt fails while the node is gone: the rates still show nothing arriving
        assert wait_until(lambda: pipe.snapshot().status.startswith("cannot open"), DEADLINE_S), pipe.snapshot().status
        retrying = pipe.snapshot()
        assert _shows_no_data(retrying), (retrying.rate_hz, retrying.link)

        board = PluggedBoard(link, seed=4)  # the board comes back (rebooted: its clock starts again)
        assert wait_until(lambda: pipe.snapshot().samples_total > before, DEADLINE_S)
        back = pipe.snapshot()
        assert back.status == f"streaming from {url}", back.status  # on the first sample, as on first connect
        # the rates recover within their window (~2 s) of the first sample after the replug
        assert wait_until(lambda: _streaming_at_rate(pipe), DEADLINE_S), (pipe.snapshot().rate_hz, pipe.snapshot().link)
    finally:
        pipe.stop()
        board.unplug()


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
