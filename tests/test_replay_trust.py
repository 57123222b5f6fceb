"""Recording and replay you can trust: a replay waits for its page, Play at the end starts over, markers
and notes reach the replay and the CSV, the recording shows its figures, and only the recordings folder opens."""

from __future__ import annotations

import time

import pytest

from studio.device import Device
from studio.pipeline import Command, Pipeline, PipelineParams
from tests.test_replay import _record
from tests.waiting import wait_until


def _pipe(**params) -> Pipeline:
    return Pipeline(PipelineParams(**params), opener=lambda u, d: Device.open(u, d))


def test_a_replay_that_waits_for_a_page_consumes_nothing_until_one_connects(tmp_path):
    path = tmp_path / "s.sfr"
    _record(path, 3.0)
    pipe = _pipe()
    pipe.start(f"replay://{path}?speed=max&hold=1&wait=page")
    try:
        assert wait_until(lambda: pipe.snapshot().replay is not None, 60)
        time.sleep(0.5)  # at speed=max the whole recording would be gone by now
        snap = pipe.snapshot()
        assert snap.samples_total == 0 and snap.link.get("bytes", 0) == 0
        assert snap.replay["position_s"] == 0.0 and snap.replay["paused"] and snap.replay["waiting_for_page"]
        pipe.page_connected()
        assert wait_until(lambda: pipe.snapshot().samples_total > 250, 60)
        assert not pipe.snapshot().replay["waiting_for_page"]
    finally:
        pipe.stop()


def test_a_page_that_connects_before_the_replay_opens_still_starts_it(tmp_path):
    path = tmp_path / "s.sfr"
    _record(path, 1.0)
    pipe = _pipe()
    pipe.page_connected()  # queued before the reader opens the file
    pipe.start(f"replay://{path}?speed=max&hold=1&wait=page")
    try:
        assert wait_until(lambda: pipe.snapshot().samples_total > 50, 60)
    finally:
        pipe.stop()


def test_studio_replay_and_the_replay_tab_both_wait_paused_at_0_until_play(tmp_path, monkeypatch):
    """Issue 29, item 6: a replay opened from the Replay tab played at once; `studio replay` played as soon as
    a page connected. Both wait, paused at 0, until Play, a page connecting or not."""
    import studio.commands.run as run_command
    from studio.cli import main

    folder = tmp_path / "recordings"
    folder.mkdir()
    _record(folder / "a.sfr", 2.0)
    _record(folder / "b.sfr", 2.0)
    urls: list[str] = []
    monkeypatch.setattr(run_command, "run_studio", lambda args, url, extra=(): urls.append(url) or 0)
    assert main(["replay", str(folder / "a.sfr"), "--speed", "max"]) == 0
    pipe = _pipe(recordings_dir=str(folder))
    pipe.start(urls[0])  # the URL `studio replay` serves
    try:
        for opened in ("a.sfr", "b.sfr"):
            assert wait_until(lambda: (pipe.snapshot().replay or {}).get("file") == opened, 60)
            pipe.page_connected()
            time.sleep(0.6)  # a.sfr at speed=max, b.sfr at 1: either would have moved by now
            snap = pipe.snapshot()
            assert snap.replay["paused"] and snap.replay["position_s"] == 0.0, (opened, snap.replay)
            assert snap.samples_total == 0, opened
            pipe.post(Command("replay_play"))
            assert wait_until(lambda: pipe.snapshot().replay["position_s"] > 0.2, 60), opened
            assert wait_until(lambda: pipe.snapshot().samples_total > 0, 60), opened
            if opened == "a.sfr":
                pipe.post(Command("replay_open", {"name": "b.sfr"}))  # from the Replay tab's list
    finally:
        pipe.stop()


def test_a_page_connecting_to_a_live_board_is_no_error():
    pipe = _pipe()
    pipe.start("sim://?seed=1")
    try:
        pipe.page_connected()
        assert wait_until(lambda: pipe.snapshot().samples_total > 0, 60)
        time.sleep(0.2)
        assert pipe.snapshot().last_error is None
    finally:
        pipe.stop()


def test_a_replay_is_at_its_end_only_once_its_last_sample_is_fused_and_shown(tmp_path):
    """The transport is at its end as soon as it hands over its last bytes; a reader that is slow to decode
    and fuse them (here: held 0.4 s right after that read) must not let the snapshot say "at the end" before
    the last sample is counted and its pose is in the snapshot."""
    path = tmp_path / "s.sfr"
    live = _record(path, 1.0)

    def slow_at_the_end(url, dialect):
        device = Device.open(url, dialect)
        device.taps.append(lambda host_t_s, chunk: time.sleep(0.4) if device.transport.at_end else None)
        return device

    pipe = Pipeline(PipelineParams(max_behind_s=float("inf")), opener=slow_at_the_end)
    pipe.start(f"replay://{path}?speed=max&hold=1")
    try:
        deadline, snap, window = time.monotonic() + 60, None, False
        while time.monotonic() < deadline:
            snap = pipe.snapshot()
            # the window: the whole recording read, its last sample not fused yet
            window = window or (snap.replay is not None and snap.replay["fraction"] == 1.0
                                and snap.samples_total < len(live))
            if snap.replay is not None and snap.replay["at_end"]:
                break
            time.sleep(0.001)
        assert snap.replay["at_end"]
        assert snap.samples_total == len(live) and snap.latest_sample.t_s == live[-1].t_s
        assert snap.orientations[snap.algorithm].t_s == live[-1].t_s
        assert window
    finally:
        pipe.stop()


def test_play_at_the_end_plays_it_again_from_the_start(tmp_path):
    path = tmp_path / "s.sfr"
    live = _record(path, 2.0)
    pipe = _pipe()
    pipe.start(f"replay://{path}?speed=max&hold=1")
    try:
        # at_end can read true a sample before the reader has fused the last one it read (noted for #28)
        assert wait_until(lambda: (pipe.snapshot().replay or {}).get("at_end")
                          and pipe.snapshot().samples_total == len(live), 15)
        first = pipe.snapshot().samples_total
        assert first == len(live) and pipe.snapshot().replay["paused"]
        pipe.post(Command("replay_speed", {"speed": "1"}))
        pipe.post(Command("replay_play"))
        # from 0 again at real time: early in the recording, not stuck at its end
        assert wait_until(lambda: 0.0 < pipe.snapshot().replay["position_s"] < 1.0
                          and not pipe.snapshot().replay["paused"], 10)
        pipe.post(Command("replay_speed", {"speed": "max"}))
        assert wait_until(lambda: pipe.snapshot().replay["at_end"] and pipe.snapshot().samples_total == 2 * first, 60)
    finally:
        pipe.stop()


# ----------------------------------------------------------------------------------------------- CSV markers

def _marked_recording(path, marks, note: str = "", reads: int = 40):
    """A sim recording with a user's marker (chunk number, text) written just after each chunk named."""
    from studio.recording import RecordingWriter
    from studio.transports.sim import SimTransport

    transport = SimTransport("sim://?seed=3&speed=max&dialect=native")
    writer = RecordingWriter(path, {"device": "sim://", "dialect": "native", "notes": note})
    for i in range(reads):
        writer.write_data(i * 0.01, transport.read(512, 0.1))
        for chunk, text in marks:
            if chunk == i:
                writer.write_mark(i * 0.01 + 0.001, {"marker": text})
        if i == 5:
            writer.write_mark(i * 0.01, {"gap": "link lost"})  # the studio's own mark: not a marker
    writer.close()
    return path


def _export(tmp_path, rec):
    import csv

    from studio.cli import main

    out = tmp_path / "out.csv"
    assert main(["export", str(rec), "--to", "csv", "-o", str(out)]) == 0
    with open(out, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        return out, list(reader.fieldnames), list(reader)


def test_csv_marker_column_carries_the_note_and_each_marker_on_its_nearest_row(tmp_path):
    import numpy as np

    from studio.export.session import load_session

    tricky = 'tapped, then "shook"\nthe board µ'
    rec = _marked_recording(tmp_path / "m.sfr", [(10, "start"), (30, tricky)], note="bench <b>1</b>")
    out, header, rows = _export(tmp_path, rec)
    assert header[-1] == "marker" and header[:-1] == header[:header.index("marker")]
    session = load_session(rec)
    assert len(rows) == len(session)
    host = session.host_t_s
    expect = {0: "note: bench <b>1</b>"}
    for chunk, text in ((10, "start"), (30, tricky)):
        chunk_t = host[np.argmin(np.abs(host - (host.min() + chunk * 0.01)))]
        expect[int(np.flatnonzero(host == chunk_t)[0])] = text  # the chunk's first sample: nearest, earliest
    got = {i: r["marker"] for i, r in enumerate(rows) if r["marker"]}
    assert got == expect
    assert sum(1 for r in rows if r["marker"]) == 3  # the link-gap mark is not a marker


def test_the_studio_reads_a_marked_csv_back_as_the_same_samples(tmp_path):
    from studio.sources import load_csv_arrays, load_samples

    for name, text in (("plain", "start"), ("quoted", 'a, "b"\nc µ')):  # pyarrow's path and the csv module's
        folder = tmp_path / name
        folder.mkdir()
        rec = _marked_recording(folder / "m.sfr", [(3, text), (20, "two")], note="n")
        out, header, rows = _export(folder, rec)
        samples = load_samples(out)
        arrays = load_csv_arrays(out)
        assert len(samples) == len(rows) == len(arrays) > 20
        assert [s.accel_g for s in samples] == [tuple(float(r[c]) for c in header[1:4]) for r in rows]
        assert arrays.samples() == samples


def test_several_markers_on_one_row_are_joined(tmp_path):
    rec = _marked_recording(tmp_path / "m.sfr", [(12, "one"), (12, "two")], reads=20)
    _, _, rows = _export(tmp_path, rec)
    assert [r["marker"] for r in rows if r["marker"]] == ["one | two"]


# ----------------------------------------------------------------------------------------------- recording figures

def test_recording_shows_elapsed_time_bytes_and_markers_and_confirms_each_marker(tmp_path):
    from web.tabs.record import recording_html

    pipe = _pipe(recordings_dir=str(tmp_path))
    pipe.start("sim://?seed=1")
    try:
        assert wait_until(lambda: pipe.snapshot().samples_total > 0, 60)
        pipe.post(Command("record_start", {"name": "figures"}))
        assert wait_until(lambda: pipe.snapshot().recording_view is not None, 60)
        assert pipe.snapshot().recording_view.markers == 0 and pipe.snapshot().recording_view.last_marker is None
        pipe.post(Command("record_mark", {"text": "first"}))
        pipe.post(Command("record_mark", {"text": "<img src=x onerror=alert(1)>"}))
        assert wait_until(lambda: pipe.snapshot().recording_view.markers == 2, 60)
        time.sleep(0.3)
        snap = pipe.snapshot()
        view = snap.recording_view
        assert view.elapsed_s > 0.2 and view.file_bytes > 100 and view.path.endswith("figures.sfr")
        assert view.last_marker.number == 2 and 0 < view.last_marker.at_s < view.elapsed_s
        page = recording_html(snap)
        assert "2 markers" in page and f"marker 2 added at {view.last_marker.at_s:.1f} s: &lt;img" in page
        assert "<img" not in page
        assert any(n.text.startswith("Marker 1 added at") and n.text.endswith(": first") for n in snap.notices)
        pipe.post(Command("record_stop"))
        assert wait_until(lambda: pipe.snapshot().recording_view is None, 60)
    finally:
        pipe.stop()


# ----------------------------------------------------------------------------------------------- replay timeline

def test_the_replay_carries_the_markers_and_note_and_seeks_to_a_marker(tmp_path):
    from web.tabs.replay import marker_label, markers_html

    rec = _marked_recording(tmp_path / "m.sfr", [(10, "start"), (300, "<b>late</b>")], note="a & b", reads=400)
    pipe = _pipe()
    pipe.start(f"replay://{rec}?speed=1&hold=1&wait=page")
    try:
        assert wait_until(lambda: pipe.snapshot().replay is not None, 60)
        r = pipe.snapshot().replay
        assert [(m.number, m.text) for m in r["markers"]] == [(1, "start"), (2, "<b>late</b>")]
        assert r["note"] == "a & b" and r["file"] == "m.sfr"
        late = r["markers"][1]
        assert late.at_s == pytest.approx(3.001, abs=1e-6)  # chunk 300 at 0.01 s each, from the first data record
        page = markers_html(r["markers"], r["note"], r["duration_s"])
        assert "a &amp; b" in page and "&lt;b&gt;late&lt;/b&gt;" in page and "<b>late" not in page
        assert marker_label(late).startswith("2. 3.0 s")
        pipe.post(Command("replay_seek", {"at_s": late.at_s}))
        assert wait_until(lambda: abs(pipe.snapshot().replay["position_s"] - 3.01) < 0.011, 60)
        assert pipe.snapshot().replay["paused"]  # seeking does not start a waiting replay by itself
        pipe.post(Command("replay_seek", {"at_s": 99.0}))
        assert wait_until(lambda: "seek time must be between 0 and" in (pipe.snapshot().last_error or ""), 60)
    finally:
        pipe.stop()


# ----------------------------------------------------------------------------------------------- session list

def test_the_session_list_names_only_recordings_inside_the_folder(tmp_path):
    from studio.session_list import list_recordings, recording_in

    folder = tmp_path / "recordings"
    folder.mkdir()
    _record(folder / "b.sfr", 1.0)
    _marked_recording(folder / "a.sfr", [], reads=20)
    (folder / "cut.sfr").write_bytes((folder / "a.sfr").read_bytes()[:-5])
    (folder / "notes.txt").write_text("x")
    (folder / "dir.sfr").mkdir()
    outside = tmp_path / "outside.sfr"
    _record(outside, 1.0)
    (folder / "link.sfr").symlink_to(outside)
    entries = list_recordings(folder)
    assert [e.name for e in entries] == ["a.sfr", "b.sfr", "cut.sfr"]
    a, b, cut = entries
    assert cut.duration_s is None and a.file_bytes == (folder / "a.sfr").stat().st_size
    from studio.recording import END, iter_records

    closing = [r.host_t_s for r in iter_records(folder / "b.sfr") if r.kind == END]
    assert b.duration_s is not None and b.duration_s == closing[0] > 0  # the 21-byte read = the full read
    for bad in ("../outside.sfr", str(outside), "link.sfr", "dir.sfr", "notes.txt", "missing.sfr", "", ".sfr",
                "a.sfr/..", "a\x00.sfr"):
        with pytest.raises(ValueError):
            recording_in(folder, bad)
    assert recording_in(folder, "a.sfr") == folder / "a.sfr"
    assert list_recordings(tmp_path / "none") == ()


def test_opening_a_recording_from_the_page_replays_it_and_refuses_anything_else(tmp_path):
    folder = tmp_path / "recordings"
    folder.mkdir()
    _marked_recording(folder / "pick.sfr", [(5, "here")], reads=60)
    _record(tmp_path / "secret.sfr", 1.0)
    pipe = _pipe(recordings_dir=str(folder))
    pipe.start("sim://?seed=1")
    try:
        assert wait_until(lambda: pipe.snapshot().samples_total > 0, 60)
        pipe.post(Command("replay_open", {"name": "../secret.sfr"}))
        assert wait_until(lambda: any("Could not open the recording" in n.text for n in pipe.snapshot().notices), 60)
        assert pipe.snapshot().replay is None and pipe.snapshot().device_url.startswith("sim://")
        pipe.post(Command("replay_open", {"name": "pick.sfr"}))
        assert wait_until(lambda: (pipe.snapshot().replay or {}).get("file") == "pick.sfr", 60)
        assert [m.text for m in pipe.snapshot().replay["markers"]] == ["here"]
        pipe.post(Command("replay_play"))  # it waits paused at 0 until Play
        assert wait_until(lambda: pipe.snapshot().samples_total > 0 and pipe.snapshot().replay["position_s"] > 0, 60)
    finally:
        pipe.stop()
