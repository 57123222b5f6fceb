"""Every transport honours one contract (open/read/write/close/timeout), plus serial specifics over real ptys."""

from __future__ import annotations

import errno
import os
import select
import signal
import subprocess
import sys
import time

import pytest

from studio.recording import DATA, MARK, RecordingWriter, iter_records
from studio.transports import open_transport, scheme_of, split_url
from studio.transports.base import EndOfStream, TransportClosed, TransportError
from studio.transports.serial import explain_open_error, parse_serial_url
from tests.ptys import PtyBoard


class TransportContract:
    """Subclasses provide `make()` → (transport, feed(bytes) or None, drain() → bytes written, or None)."""

    def make(self, tmp_path):
        raise NotImplementedError

    def test_read_returns_bytes_or_empty_within_the_timeout(self, tmp_path):
        transport, feed, _ = self.make(tmp_path)
        try:
            if feed:
                feed(b"hello")
            got = b""
            deadline = time.monotonic() + 5
            while len(got) < 5 and time.monotonic() < deadline:
                got += transport.read(4096, 0.05)
            assert len(got) >= 5
            if feed:
                assert got == b"hello"
                start = time.monotonic()
                assert transport.read(4096, 0.1) == b""
                assert 0.05 <= time.monotonic() - start < 1.0
        finally:
            transport.close()

    def test_read_respects_max_bytes(self, tmp_path):
        transport, feed, _ = self.make(tmp_path)
        try:
            if feed:
                feed(b"x" * 100)
                time.sleep(0.05)
            chunk = b""
            deadline = time.monotonic() + 5
            while not chunk and time.monotonic() < deadline:
                chunk = transport.read(7, 0.05)
            assert 1 <= len(chunk) <= 7
        finally:
            transport.close()

    def test_write_reaches_the_board_or_is_accepted(self, tmp_path):
        transport, _, drain = self.make(tmp_path)
        try:
            transport.write(b"RST ")
            if drain:
                assert drain() == b"RST "
        finally:
            transport.close()

    def test_close_is_idempotent_and_reads_after_close_fail(self, tmp_path):
        transport, _, _ = self.make(tmp_path)
        transport.close()
        transport.close()
        with pytest.raises((TransportClosed, TransportError, OSError, ValueError, TypeError)):
            for _ in range(3):
                transport.read(10, 0.01)

    def test_info_names_a_url_that_opens_again(self, tmp_path):
        transport, _, _ = self.make(tmp_path)
        try:
            assert transport.info.url
            assert scheme_of(transport.info.url) in ("serial", "sim", "replay", "hid")
        finally:
            transport.close()


class TestSimTransport(TransportContract):
    def make(self, tmp_path):
        return open_transport("sim://?seed=1&rate=200"), None, None


class TestReplayTransport(TransportContract):
    def make(self, tmp_path):
        path = tmp_path / "r.sfr"
        w = RecordingWriter(path, {"device": "test://", "dialect": "native"})
        for i in range(50):
            w.write_data(None, bytes([i]) * 10)
        w.close()
        return open_transport(f"replay://{path}?speed=max"), None, None

    def test_end_of_recording_is_end_of_stream(self, tmp_path):
        transport, _, _ = self.make(tmp_path)
        total = b""
        with pytest.raises(EndOfStream):
            while True:
                total += transport.read(4096, 0.01)
        assert total == b"".join(bytes([i]) * 10 for i in range(50))


class TestSerialTransport(TransportContract):
    def make(self, tmp_path):
        board = PtyBoard(tmp_path / "ttyBOARD")
        transport = open_transport(f"serial://{board.link}?baud=115200")
        self._board = board

        def drain():
            r, _, _ = select.select([board.master], [], [], 2)
            return board.receive() if r else b""

        return transport, board.send, drain

    def teardown_method(self, _method):
        board = getattr(self, "_board", None)
        if board:
            board.close()

    def test_a_second_open_of_the_same_port_says_busy(self, tmp_path):
        transport, _, _ = self.make(tmp_path)
        try:
            with pytest.raises(TransportError, match="busy"):
                open_transport(str(self._board.link))
        finally:
            transport.close()

    def test_unplug_is_transport_closed(self, tmp_path):
        transport, feed, _ = self.make(tmp_path)
        feed(b"abc")
        time.sleep(0.05)
        assert transport.read(10, 0.5) == b"abc"
        self._board.unplug()
        with pytest.raises(TransportClosed):
            for _ in range(50):
                transport.read(10, 0.02)
        transport.close()


def test_missing_port_is_a_clear_error(tmp_path):
    with pytest.raises(TransportError, match="does not exist"):
        open_transport(str(tmp_path / "ttyNONE").replace(str(tmp_path), "/dev"))


def test_permission_and_busy_errors_say_what_to_do():
    assert "dialout" in explain_open_error("/dev/ttyACM0", OSError(errno.EACCES, "Permission denied"))
    assert "busy" in explain_open_error("/dev/ttyACM0", OSError(errno.EBUSY, "Device or resource busy"))


def test_serial_url_options_are_parsed_and_bad_ones_rejected():
    path, kw = parse_serial_url("serial:///dev/ttyUSB0?baud=921600&parity=E&rtscts=1")
    assert path == "/dev/ttyUSB0" and kw["baudrate"] == 921600 and kw["parity"] == "E" and kw["rtscts"] is True
    assert parse_serial_url("COM3")[0] == "COM3"
    with pytest.raises(TransportError, match="unknown serial option"):
        parse_serial_url("serial:///dev/ttyUSB0?baudrate=9600")
    with pytest.raises(TransportError, match="parity"):
        parse_serial_url("serial:///dev/ttyUSB0?parity=X")


def test_urls_choose_their_transport():
    assert scheme_of("/dev/ttyACM0") == "serial" and scheme_of("COM7") == "serial"
    assert split_url("sim://?profile=still&seed=4") == ("", {"profile": "still", "seed": "4"})
    with pytest.raises(TransportError, match="unknown scheme"):
        scheme_of("ftp://x")


def test_record_keeps_data_from_before_and_after_an_unplug(tmp_path):
    board = PtyBoard(tmp_path / "ttyACM_sim")
    out = tmp_path / "session.sfr"
    proc = subprocess.Popen([sys.executable, "-m", "studio", "record", f"serial://{board.link}", "-o", str(out),
                             "--dialect", "native"], stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: out.exists() and "waiting for data" in _peek(proc), 20)
        board.send(b"BEFORE-UNPLUG" * 10)
        time.sleep(1.5)  # ≥ one flush period
        board.unplug()
        time.sleep(1.0)
        board.plug()  # the same symlinked path comes back (a new pty)
        deadline = time.monotonic() + 20
        data = b""
        while time.monotonic() < deadline and b"AFTER-REPLUG" not in data:
            board.send(b"AFTER-REPLUG" * 10)
            time.sleep(0.5)
            data = b"".join(r.payload for r in iter_records(out) if r.kind == DATA)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
        board.close()
    records = list(iter_records(out))
    data = b"".join(r.payload for r in records if r.kind == DATA)
    assert b"BEFORE-UNPLUG" in data and b"AFTER-REPLUG" in data
    marks = [r.json() for r in records if r.kind == MARK]
    assert any(m.get("link", {}).get("state") == "lost" for m in marks), marks
    assert any(m.get("link", {}).get("state") == "reconnected" for m in marks), marks


_STDERR: dict[int, str] = {}


def _peek(proc) -> str:
    """What the process printed on stderr so far (non-blocking)."""
    buf = _STDERR.setdefault(proc.pid, "")
    while select.select([proc.stderr], [], [], 0)[0]:
        line = proc.stderr.readline()
        if not line:
            break
        buf += line
    _STDERR[proc.pid] = buf
    return buf


def _wait_for(predicate, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError("timed out")


def test_a_killed_recorder_leaves_a_readable_file(tmp_path):
    board = PtyBoard(tmp_path / "ttyKILL")
    out = tmp_path / "killed.sfr"
    proc = subprocess.Popen([sys.executable, "-m", "studio", "record", str(board.link), "-o", str(out),
                             "--dialect", "native"], stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: out.exists() and "waiting for data" in _peek(proc), 20)
        for _ in range(10):
            board.send(b"0123456789" * 20)
            time.sleep(0.1)
        time.sleep(1.5)  # past a flush
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        board.close()
    report: list = []
    data = b"".join(r.payload for r in iter_records(out, report) if r.kind == DATA)
    assert len(data) == 2000
    assert report[0].clean_end is False


def test_a_replugged_usb_board_is_found_again_at_a_new_path(tmp_path, monkeypatch):
    """The board left /dev/ttyACM0 and came back as another node: its VID/PID/serial lead to it."""
    import studio.transports.serial as serial_mod
    from studio.device import Device
    from studio.pipeline import Pipeline, PipelineParams
    from studio.transports.base import TransportInfo
    from tests.test_pipeline import _wait

    first = PtyBoard(tmp_path / "ttyACM0")
    identity = TransportInfo(url="", kind="serial", vid=0x1FC9, pid=0x0094, serial_number="ABC123")

    class FakePort:
        def __init__(self, device):
            self.device, self.vid, self.pid, self.serial_number = device, 0x1FC9, 0x0094, "ABC123"
            self.manufacturer, self.product, self.description = "NXP", "FRDM-K64F", "OpenSDA"

    current = {"path": str(first.link)}
    monkeypatch.setattr(serial_mod.serial.tools.list_ports, "comports", lambda: [FakePort(current["path"])])
    pipe = Pipeline(PipelineParams(reconnect_initial_s=0.05, reconnect_max_s=0.1),
                    opener=lambda u, d: Device.open(u, "native"))
    pipe.start(f"serial://{first.link}?baud=115200")
    try:
        assert _wait(lambda: "waiting for data" in pipe.snapshot().status, 60)
        first.unplug()
        second = PtyBoard(tmp_path / "ttyACM1")
        current["path"] = str(second.link)
        assert _wait(lambda: pipe.snapshot().link.get("reconnects", 0) >= 1, 60)
        assert _wait(lambda: "waiting for data" in pipe.snapshot().status, 60), pipe.snapshot().status
        second.send(b"\x00")
        assert serial_mod.same_board_url(f"serial://{first.link}?baud=115200", identity.vid, identity.pid,
                                         identity.serial_number) == f"serial://{second.link}?baud=115200"
    finally:
        pipe.stop()
        first.close()


class TestRawHidTransport(TransportContract):
    """A vendor-defined raw HID board carrying a byte stream, at the hidapi boundary (fake hid.device)."""

    def make(self, tmp_path):
        from studio.transports.hid import HidTransport
        from tests.test_hid_transport import RAW_ENTRY, RAW_PID, RAW_VID, VENDOR_DESC, FakeHidDevice, enumerator

        class BlockingFake(FakeHidDevice):
            """hid_read_timeout blocks for up to timeout_ms when no report is queued, as hidapi does."""

            def read(self, max_length, timeout_ms=0):
                if not self.reports and timeout_ms > 0 and not self.closed:
                    time.sleep(timeout_ms / 1000)
                return super().read(max_length, timeout_ms)

        self.fake = BlockingFake(VENDOR_DESC)
        transport = HidTransport(f"hid://{RAW_VID:04x}:{RAW_PID:04x}", device_factory=lambda: self.fake,
                                 enumerate_fn=enumerator(RAW_ENTRY))

        def feed(data: bytes) -> None:
            for i in range(0, len(data), 63):  # byte 0 of each report counts the valid bytes after it
                part = data[i:i + 63]
                self.fake.reports.append(bytes([len(part)]) + part + bytes(63 - len(part)))

        def drain() -> bytes:
            out = b""
            for report in self.fake.writes:
                body = report[1:]  # hidapi's leading report-ID byte (0: no IDs)
                out += body[1:1 + body[0]]
            return out

        return transport, feed, drain
