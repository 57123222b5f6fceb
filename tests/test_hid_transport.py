"""hid:// at the hidapi boundary: a fake `hid.device` plays real descriptors and reports."""

from __future__ import annotations

import struct
from collections import deque
from pathlib import Path

import pytest

import studio.transports.hid as hidmod
from firmware_protocol import hid_sensor as hs
from studio.dialects.hid import HidDecoder, read_descriptor_file
from studio.samples import BoardInfo, Sample
from studio.transports.base import Transport, TransportClosed, TransportError
from studio.transports.hid import HidTransport, hid_url, list_hid_devices, parse_hid_url, read_device_descriptor

DATA = Path(__file__).parent / "data" / "hid"
AMD_VID, AMD_PID = 0x1022, 0x0001
RAW_VID, RAW_PID = 0x1FC9, 0x0094

VENDOR_DESC = bytes([  # 64-byte input and output reports on page 0xFF00, no report IDs
    0x06, 0x00, 0xFF, 0x09, 0x01, 0xA1, 0x01, 0x15, 0x00, 0x26, 0xFF, 0x00, 0x75, 0x08,
    0x95, 0x40, 0x09, 0x01, 0x81, 0x02, 0x95, 0x40, 0x09, 0x01, 0x91, 0x02, 0xC0,
])
VENDOR_DESC_IDS = bytes([  # input report 7 and output report 8, 32 bytes each
    0x06, 0x00, 0xFF, 0x09, 0x01, 0xA1, 0x01, 0x85, 0x07, 0x15, 0x00, 0x26, 0xFF, 0x00, 0x75, 0x08,
    0x95, 0x20, 0x09, 0x01, 0x81, 0x02, 0x85, 0x08, 0x95, 0x20, 0x09, 0x01, 0x91, 0x02, 0xC0,
])


class FakeHidDevice:
    """The methods of cython-hidapi's `hid.device`, with its error behaviour.

    `reports` are returned by read() one per call (an Exception instance in the queue is raised
    there, as hidapi raises OSError("read error") on unplug); feature reports live in `features`
    keyed by report ID and always start with that ID, as get_feature_report returns them.
    """

    def __init__(self, descriptor: bytes | None, reports=(), features=None, *, open_error: Exception | None = None,
                 manufacturer="AMD", product="Sensor Fusion Hub", serial="SN1", refuse_features=False):
        self.descriptor = descriptor
        self.reports = deque(reports)
        self.features = dict(features or {})
        self.sent_features: list[bytes] = []
        self.writes: list[bytes] = []
        self.read_timeouts: list[int] = []
        self.open_error = open_error
        self.opened = None
        self.closed = False
        self.nonblocking = False
        self.refuse_features = refuse_features
        self.strings = (manufacturer, product, serial)

    def _check(self):
        if self.opened is None or self.closed:
            raise ValueError("not open")

    def open(self, vendor_id=0, product_id=0, serial_number=None):
        if self.open_error:
            raise self.open_error
        self.opened = ("ids", vendor_id, product_id, serial_number)

    def open_path(self, path):
        if self.open_error:
            raise self.open_error
        self.opened = ("path", path)

    def read(self, max_length, timeout_ms=0):
        self._check()
        self.read_timeouts.append(timeout_ms)
        if not self.reports:
            return []
        r = self.reports.popleft()
        if isinstance(r, Exception):
            raise r
        return list(r[:max_length])

    def get_report_descriptor(self):
        self._check()
        if self.descriptor is None:
            raise OSError("ioctl (GRDESC) failed")
        return list(self.descriptor)

    def get_feature_report(self, report_num, max_length):
        self._check()
        if self.refuse_features or report_num not in self.features:
            raise OSError("get_feature_report failed")
        return list(self.features[report_num][:max_length])

    def send_feature_report(self, buff):
        self._check()
        data = bytes(buff)
        self.sent_features.append(data)
        self.features[data[0]] = data
        return len(data)

    def write(self, buff):
        self._check()
        self.writes.append(bytes(buff))
        return len(buff)

    def set_nonblocking(self, v):
        self._check()
        self.nonblocking = bool(v)
        return 0

    def close(self):
        self.closed = True

    def error(self):
        return "fake error"

    def get_manufacturer_string(self):
        return self.strings[0]

    def get_product_string(self):
        return self.strings[1]

    def get_serial_number_string(self):
        return self.strings[2]


def entry(vid, pid, page, usage, path, serial="SN1", product="Board", interface=0):
    return {"path": path, "vendor_id": vid, "product_id": pid, "serial_number": serial, "release_number": 0x100,
            "manufacturer_string": "Maker", "product_string": product, "usage_page": page, "usage": usage,
            "interface_number": interface}


def enumerator(*entries):
    def enumerate_(vendor_id=0, product_id=0):
        return [dict(e) for e in entries
                if vendor_id in (0, e["vendor_id"]) and product_id in (0, e["product_id"])]
    return enumerate_


AMD_ENTRY = entry(AMD_VID, AMD_PID, 0x20, 0x73, b"/dev/hidraw-fake-amd", product="SFH accel")
RAW_ENTRY = entry(RAW_VID, RAW_PID, 0xFF00, 0x01, b"/dev/hidraw-fake-raw", product="MKxx board")
KEYBOARD = entry(0x046D, 0xC31C, 0x01, 0x06, b"/dev/hidraw-kbd", product="Keyboard")
MOUSE = entry(0x046D, 0xC077, 0x01, 0x02, b"/dev/hidraw-mouse", product="Mouse")


def amd_accel_report(z: int) -> bytes:
    return bytes([1, 1, 3]) + struct.pack("<iiiB", 0, 0, z, 0)


def amd_features() -> dict[int, bytes]:
    # connection 0, reporting state 0 (no events), power 0 (undefined), sensor state 1, interval 200 ms
    return {1: bytes([1, 0, 0, 0, 1]) + struct.pack("<IHhh", 200, 5, 1000, -1000)}


def open_amd(url=None, reports=(), **kw) -> tuple[HidTransport, FakeHidDevice]:
    dev = FakeHidDevice(read_descriptor_file(DATA / "amd_sfh_accel3.h"), reports, amd_features(), **kw)
    t = HidTransport(url or f"hid://{AMD_VID:04x}:{AMD_PID:04x}", device_factory=lambda: dev,
                     enumerate_fn=enumerator(AMD_ENTRY, KEYBOARD))
    return t, dev


def drain(t: HidTransport, max_bytes=4096) -> bytes:
    out = b""
    while True:
        chunk = t.read(max_bytes, timeout_s=0.001)
        if not chunk:
            return out
        out += chunk


# ------------------------------------------------------------------ URLs and listing

def test_parse_hid_url_forms():
    u = parse_hid_url("hid://1fc9:0094")
    assert (u.vid, u.pid, u.serial, u.mode, u.interval_ms, u.configure) == (0x1FC9, 0x94, None, "auto", None, True)
    u = parse_hid_url("hid://0x1FC9:0x0094/AB%2FCD?mode=raw&framing=none&interval_ms=20&configure=0")
    assert (u.serial, u.mode, u.framing, u.interval_ms, u.configure) == ("AB/CD", "raw", "none", 20.0, False)
    assert hid_url(0x1FC9, 0x94, "AB/CD", "raw") == "hid://1fc9:0094/AB%2FCD?mode=raw"
    assert parse_hid_url(hid_url(0x1FC9, 0x94, "AB/CD?x")).serial == "AB/CD?x"


@pytest.mark.parametrize("url, words", [
    ("hid://1fc9", "VID:PID"),
    ("hid://zz:0094", "not a hex"),
    ("hid://1fc9:10000", "16 bits"),
    ("hid://1fc9:0094?mode=usb", "mode"),
    ("hid://1fc9:0094?interval_ms=-3", "interval_ms"),
    ("hid://1fc9:0094?interval_ms=fast", "interval_ms"),
    ("hid://1fc9:0094?speed=1", "unknown hid option"),
    ("hid://1fc9:0094?configure=yes", "configure"),
])
def test_bad_urls_are_explained(url, words):
    with pytest.raises(TransportError, match=words):
        parse_hid_url(url)


def test_list_hid_devices_kinds_and_skips():
    both_raw = entry(0x2000, 0x0002, 0xFF00, 0x01, b"/dev/hidraw-b1", serial="", interface=1)
    both_sensor = entry(0x2000, 0x0002, 0x20, 0x01, b"/dev/hidraw-b0", serial="", interface=0)
    dup = dict(AMD_ENTRY, usage=0x76)  # a second top-level collection of the same interface
    devices = list_hid_devices(enumerator(KEYBOARD, AMD_ENTRY, dup, MOUSE, RAW_ENTRY, both_raw, both_sensor))
    got = sorted((d.kind, d.url) for d in devices)
    assert got == [
        ("hid-raw", "hid://1fc9:0094/SN1"),
        ("hid-raw", "hid://2000:0002?mode=raw"),
        ("hid-sensor", "hid://1022:0001/SN1"),
        ("hid-sensor", "hid://2000:0002?mode=sensor"),
    ]
    amd = [d for d in devices if d.vid == AMD_VID][0].to_json()
    assert amd["pid"] == AMD_PID and amd["serial_number"] == "SN1" and "sensor hub" in amd["description"]
    assert set(amd) >= {"url", "kind", "description", "vid", "pid", "serial_number"}


def test_list_hid_devices_survives_a_broken_backend():
    def broken(*_):
        raise OSError("hidapi backend failed")
    assert list_hid_devices(broken) == []
    assert isinstance(list_hid_devices(), list)  # the real hidapi: no HID devices in this sandbox is fine


# ------------------------------------------------------------------ sensor devices

def test_sensor_open_configures_reporting_and_interval():
    t, dev = open_amd(f"hid://{AMD_VID:04x}:{AMD_PID:04x}?interval_ms=20")
    assert isinstance(t, Transport)
    assert t.dialect_hint == "hid" and t.mode == "sensor"
    assert t.descriptor == read_descriptor_file(DATA / "amd_sfh_accel3.h")
    assert t.info.kind == "hid-sensor" and t.info.vid == AMD_VID and t.info.serial_number == "SN1"
    assert dev.opened == ("path", b"/dev/hidraw-fake-amd") and dev.nonblocking
    (sent,) = dev.sent_features
    # reporting state -> all events (index 1), power -> D0 (index 1), interval 20 ms; the rest kept
    assert sent == bytes([1, 0, 1, 1, 1]) + struct.pack("<IHhh", 20, 5, 1000, -1000)
    assert t.warnings == []


def test_configure_off_sends_nothing():
    t, dev = open_amd(f"hid://{AMD_VID:04x}:{AMD_PID:04x}?configure=0")
    assert dev.sent_features == []


def test_refused_feature_reports_are_warnings_not_failures():
    t, dev = open_amd(refuse_features=True)
    assert t.mode == "sensor" and dev.sent_features == []
    assert any("get_feature_report" in w for w in t.warnings)


def test_set_report_interval_later():
    t, dev = open_amd()
    assert t.set_report_interval(50) == []
    assert struct.unpack_from("<I", dev.sent_features[-1], 5)[0] == 50
    assert dev.sent_features[-1][2:4] == bytes([1, 1])  # still all events / D0 from the open


def test_sensor_stream_decodes_end_to_end():
    reports = [amd_accel_report(-100), amd_accel_report(-95), amd_accel_report(-105)]
    t, dev = open_amd(reports=reports)
    stream = drain(t)
    assert stream.startswith(hs.frame_descriptor(t.descriptor))
    decoder = HidDecoder()  # the descriptor travels in the stream
    items = decoder.feed(stream, host_t_s=1.0)
    assert isinstance(items[0], BoardInfo)
    zs = [i.accel_g[2] for i in items if isinstance(i, Sample)]
    assert zs == pytest.approx([1.0, 0.95, 1.05])
    assert t.stats["reports"] == 3


def test_read_respects_max_bytes_and_keeps_the_rest():
    t, _ = open_amd(reports=[amd_accel_report(-100)])
    parts = []
    while True:
        chunk = t.read(7, timeout_s=0.001)
        if not chunk:
            break
        assert len(chunk) <= 7
        parts.append(chunk)
    whole = b"".join(parts)
    assert whole == hs.frame_descriptor(t.descriptor) + hs.frame_report(amd_accel_report(-100))


def test_read_times_out_with_nothing():
    t, dev = open_amd()
    drain(t)
    assert t.read(4096, timeout_s=0.05) == b""
    assert 50 in dev.read_timeouts  # the wait is hidapi's read timeout, in ms


def test_unplug_is_transport_closed_after_the_data_already_read():
    t, dev = open_amd(reports=[amd_accel_report(-100), OSError("read error")])
    stream = t.read(4096, timeout_s=0.01)
    assert stream.endswith(hs.frame_report(amd_accel_report(-100)))
    with pytest.raises(TransportClosed, match="went away"):
        t.read(4096, timeout_s=0.01)
    with pytest.raises(TransportClosed):
        t.read(4096, timeout_s=0.01)
    assert dev.closed
    t.close()
    t.close()


def test_sensor_devices_refuse_stream_writes():
    t, _ = open_amd()
    with pytest.raises(TransportError, match="feature reports"):
        t.write(b"RST ")


def test_no_descriptor_from_device_is_explained(tmp_path):
    dev = FakeHidDevice(None, features=amd_features())
    with pytest.raises(TransportError, match=r"\?descriptor=FILE"):
        HidTransport(f"hid://{AMD_VID:04x}:{AMD_PID:04x}", device_factory=lambda: dev,
                     enumerate_fn=enumerator(AMD_ENTRY))
    assert dev.closed
    dev = FakeHidDevice(None, features=amd_features())
    t = HidTransport(f"hid://{AMD_VID:04x}:{AMD_PID:04x}?descriptor={DATA / 'amd_sfh_accel3.h'}",
                     device_factory=lambda: dev, enumerate_fn=enumerator(AMD_ENTRY))
    assert t.mode == "sensor" and t.view.sensors[0].kind == "accelerometer"


def test_read_device_descriptor_does_not_configure():
    dev = FakeHidDevice(read_descriptor_file(DATA / "amd_sfh_gyro3.h"), features={})
    got = read_device_descriptor(f"hid://{AMD_VID:04x}:{AMD_PID:04x}", device_factory=lambda: dev,
                                 enumerate_fn=enumerator(AMD_ENTRY))
    assert got == read_descriptor_file(DATA / "amd_sfh_gyro3.h")
    assert dev.sent_features == [] and dev.closed


# ------------------------------------------------------------------ vendor raw HID

def open_raw(descriptor=VENDOR_DESC, reports=(), url=None):
    dev = FakeHidDevice(descriptor, reports, manufacturer="NXP", product="FRDM", serial="R1")
    t = HidTransport(url or f"hid://{RAW_VID:04x}:{RAW_PID:04x}", device_factory=lambda: dev,
                     enumerate_fn=enumerator(RAW_ENTRY, KEYBOARD))
    return t, dev


def pad(data: bytes, size: int) -> bytes:
    return data + bytes(size - len(data))


def test_raw_reports_strip_the_length_framing():
    t, _ = open_raw(reports=[pad(bytes([5]) + b"hello", 64), pad(bytes([3]) + b"abcXYZ", 64)])
    assert t.dialect_hint is None and t.mode == "raw" and t.info.kind == "hid-raw"
    assert drain(t) == b"helloabc"
    assert t.stats["framing_errors"] == 0


def test_raw_bad_length_byte_is_clamped_and_counted():
    t, _ = open_raw(reports=[bytes([9]) + b"abc"])
    assert drain(t) == b"abc"
    assert t.stats["framing_errors"] == 1


def test_raw_with_report_ids():
    t, _ = open_raw(VENDOR_DESC_IDS, reports=[pad(bytes([7, 2]) + b"ok", 33)])
    assert drain(t) == b"ok"


def test_raw_framing_none_passes_whole_reports():
    t, _ = open_raw(reports=[b"ABCD"], url=f"hid://{RAW_VID:04x}:{RAW_PID:04x}?framing=none")
    assert drain(t) == b"ABCD"


def test_raw_write_splits_into_framed_output_reports():
    t, dev = open_raw()
    t.write(b"x" * 100)
    assert [len(w) for w in dev.writes] == [65, 65]  # report number 0 + 64 data bytes
    assert dev.writes[0][:2] == bytes([0, 63]) and dev.writes[1][:2] == bytes([0, 37])
    assert dev.writes[0][2:65] == b"x" * 63 and dev.writes[1][2:39] == b"x" * 37 and dev.writes[1][39:] == bytes(26)
    t2, dev2 = open_raw(VENDOR_DESC_IDS)
    t2.write(b"RST ")
    assert dev2.writes == [bytes([8, 4]) + b"RST " + bytes(27)]


def test_raw_unplug_during_write():
    t, dev = open_raw()

    def gone(_):
        raise OSError("write error")
    dev.write = gone
    with pytest.raises(TransportClosed):
        t.write(b"abc")


# ------------------------------------------------------------------ open errors

def test_no_such_device():
    with pytest.raises(TransportError, match="no HID device 1234:5678 is connected"):
        HidTransport("hid://1234:5678", device_factory=FakeHidDevice, enumerate_fn=enumerator(KEYBOARD))
    with pytest.raises(TransportError, match="serial 'nope'"):
        HidTransport(f"hid://{AMD_VID:04x}:{AMD_PID:04x}/nope", device_factory=FakeHidDevice,
                     enumerate_fn=enumerator(AMD_ENTRY))
    with pytest.raises(TransportError, match="no HID device"):
        HidTransport("hid://1234:5678")  # the real hidapi, with nothing plugged in


def test_wrong_mode_for_the_device():
    with pytest.raises(TransportError, match="no raw interface"):
        open_amd(f"hid://{AMD_VID:04x}:{AMD_PID:04x}?mode=raw")


def test_busy_device_message(monkeypatch):
    monkeypatch.setattr(hidmod.sys, "platform", "linux")
    dev = FakeHidDevice(VENDOR_DESC, open_error=OSError("open failed"))
    with pytest.raises(TransportError) as exc:
        HidTransport(f"hid://{RAW_VID:04x}:{RAW_PID:04x}", device_factory=lambda: dev,
                     enumerate_fn=enumerator(RAW_ENTRY))
    text = str(exc.value)
    assert "could not be opened" in text and "another program" in text and "udev" in text


def test_permission_denied_message(monkeypatch):
    monkeypatch.setattr(hidmod, "_node_access", lambda path: False)
    dev = FakeHidDevice(VENDOR_DESC, open_error=OSError("open failed"))
    with pytest.raises(TransportError, match="permission denied on /dev/hidraw-fake-raw") as exc:
        HidTransport(f"hid://{RAW_VID:04x}:{RAW_PID:04x}", device_factory=lambda: dev,
                     enumerate_fn=enumerator(RAW_ENTRY))
    assert 'ATTRS{idVendor}=="1fc9"' in str(exc.value)


def test_open_by_ids_when_enumeration_fails():
    def broken(*_):
        raise OSError("enumerate failed")
    dev = FakeHidDevice(VENDOR_DESC)
    t = HidTransport(f"hid://{RAW_VID:04x}:{RAW_PID:04x}/R1", device_factory=lambda: dev, enumerate_fn=broken)
    assert dev.opened == ("ids", RAW_VID, RAW_PID, "R1") and t.mode == "raw"
