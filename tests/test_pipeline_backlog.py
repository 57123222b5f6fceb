"""A reader that cannot keep up: commands are still taken, the recording still gets every byte, old samples are shed."""

import math
import threading
import time
from dataclasses import replace

from studio.pipeline import Command, Listener, Pipeline, PipelineParams
from studio.samples import BoardInfo, Sample
from studio.transports.base import EndOfStream
from tests.test_pipeline import ScriptedDevice, _samples
from tests.waiting import wait_until
from web.status import status_level


class SlowFusion(Listener):
    """Makes every sample cost `cost_s` on the reader thread, as too many boards on a slow machine do."""

    def __init__(self, pipe: Pipeline, cost_s: float = 0.002) -> None:
        self.pipe, self.cost_s = pipe, cost_s
        self.raw_while_behind = 0
        self.samples = 0

    def on_raw(self, host_t_s, chunk) -> None:
        if 0 < self.samples < 1500:
            self.raw_while_behind += 1

    def on_sample(self, sample, orientations) -> None:
        self.samples += 1
        time.sleep(self.cost_s)


class ChattyDevice(ScriptedDevice):
    """Every read brings a few raw bytes (as a streaming board does); the scripted items come once."""

    def dialect_name(self):
        return "test"

    def poll(self, timeout_s=0.05, max_bytes=65536):
        for tap in self.taps:
            tap(time.monotonic(), b"\x00" * 16)
        if self.batches:
            return self.batches.pop(0)
        time.sleep(timeout_s)
        return []


def test_record_is_heard_and_fed_while_a_long_read_is_still_being_fused(tmp_path):
    device = ChattyDevice([_samples(1500)], close_at_end=False)
    # every sample is to be fused (a busy machine would shed those past max_behind_s: tested below)
    pipe = Pipeline(PipelineParams(recordings_dir=str(tmp_path), max_behind_s=math.inf),
                    opener=lambda url, dialect: device)
    slow = SlowFusion(pipe)
    pipe.subscribe(slow)
    pipe.start("test://")
    try:
        assert wait_until(lambda: slow.samples > 0, 60)
        pipe.post(Command("record_start", {"name": "late", "note": ""}))
        assert wait_until(lambda: pipe.snapshot().recording is not None, 60)
        # 1500 samples at 2 ms each take 3 s: the old loop started the recording only after all of them
        assert pipe.snapshot().samples_total < 1500
        assert wait_until(lambda: slow.samples >= 1500, 60)
        assert slow.raw_while_behind >= 5, "the link was read (and recorded) while the backlog was fused"
    finally:
        pipe.stop()
    assert (tmp_path / "late.sfr").stat().st_size > 0


def test_samples_read_longer_ago_than_max_behind_are_shed_counted_and_said_once():
    now = time.monotonic()
    old = [replace(s, host_t_s=now - 30.0) for s in _samples(300)]
    board = BoardInfo("test", name="kept", rate_hz=100.0)
    device = ScriptedDevice([[*old[:150], board, *old[150:], *_samples(50, t0=10.0)]], close_at_end=False)
    pipe = Pipeline(PipelineParams(max_behind_s=5.0), opener=lambda url, dialect: device)
    pipe.start("test://")
    try:
        assert wait_until(lambda: pipe.snapshot().samples_total + pipe.snapshot().link.get("not_fused", 0) == 350, 60)
        snap = pipe.snapshot()
        assert snap.board is not None and snap.board.name == "kept", "board information is never shed"
        assert snap.link["not_fused"] >= 150
        warnings = [n.text for n in snap.notices if "cannot keep up" in n.text]
        assert len(warnings) == 1 and "recording keeps them all" in warnings[0]
    finally:
        pipe.stop()


class EndingDevice(ScriptedDevice):
    def poll(self, timeout_s=0.05, max_bytes=65536):
        if self.batches:
            return self.batches.pop(0)
        raise EndOfStream("end of the recording")


def test_the_end_of_a_recording_comes_after_all_of_its_samples():
    device = EndingDevice([_samples(300)])
    pipe = Pipeline(opener=lambda url, dialect: device)
    slow = SlowFusion(pipe, cost_s=0.001)
    pipe.subscribe(slow)
    pipe.start("test://")
    try:
        assert pipe.finished.wait(10.0)
        assert pipe.snapshot().samples_total == 300 and slow.samples == 300
        assert pipe.snapshot().status.startswith("finished")
    finally:
        pipe.stop()


def test_a_studio_behind_its_boards_says_so_rather_than_no_data():
    snap = replace(Pipeline().snapshot(), status="streaming from sim://", device_url="sim://", rate_hz=100.0,
                   latest_sample=Sample(t_s=1.0, host_t_s=90.0), handled_host_t_s=99.9)
    level, text = status_level(snap, now_s=100.0)
    assert level == "warning" and "10 s behind sim://" in text and "cannot keep up" in text
    # nothing handled for a while either: that is silence, not slowness
    stuck = replace(snap, handled_host_t_s=95.0)
    level, text = status_level(stuck, now_s=100.0)
    assert level == "error" and "no data from sim:// for 10 s" in text
    caught_up = replace(snap, latest_sample=Sample(t_s=1.0, host_t_s=99.8))
    assert status_level(caught_up, now_s=100.0) == ("ok", "streaming from sim://")


def test_a_pose_snapshot_carries_the_orientations_of_a_full_one_and_copies_no_chart():
    device = ScriptedDevice([_samples(50)], close_at_end=False)
    pipe = Pipeline(opener=lambda url, dialect: device)
    pipe.start("test://")
    try:
        assert wait_until(lambda: pipe.snapshot().samples_total == 50, 60)
        full, pose = pipe.snapshot(), pipe.pose_snapshot()
        assert (pose.algorithm, pose.frame) == (full.algorithm, full.frame)
        assert set(pose.orientations) == set(full.orientations) and "ecompass" in pose.orientations
        for name, o in full.orientations.items():  # the same objects: nothing recomputed (NaN extras defeat ==)
            assert pose.orientations[name] is o
        assert not hasattr(pose, "chart")
    finally:
        pipe.stop()


def test_a_display_waiting_for_the_next_sample_is_woken_when_it_is_fused_and_not_kept_waiting_without_one():
    device = ScriptedDevice([_samples(50)], close_at_end=False)
    pipe = Pipeline(opener=lambda url, dialect: device)
    assert pipe.wait_for_next_sample(60.0) is False, "no reader: at once"
    pipe.start("test://")
    try:
        assert wait_until(lambda: pipe.snapshot().samples_total == 50, 60)
        assert pipe.wait_for_next_sample(0.05) is False, "the script is spent: no sample comes"
        # the next one is fused while the display waits: it is woken, with that sample in the snapshot
        threading.Timer(0.2, lambda: device.batches.append(_samples(1, t0=1.0))).start()
        assert pipe.wait_for_next_sample(60.0) is True
        assert pipe.pose_snapshot().samples_total == 51
    finally:
        pipe.stop()
