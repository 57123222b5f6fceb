"""hid:// — USB-HID boards through hidapi: HID sensor hubs (usage page 0x20) and vendor raw HID.

URL: hid://VID:PID[/SERIAL][?mode=auto|sensor|raw&interval_ms=N&configure=1|0&framing=length|none
&descriptor=FILE&report_ids=0|1]. VID and PID are hex (`hid://1fc9:0094`); SERIAL is
percent-encoded when it holds '/', '?' or '%'.

- Sensor devices (`dialect_hint = "hid"`): read() returns the HID byte stream that
  `studio.dialects.hid.HidDecoder.feed` decodes: first the report descriptor as one frame
  (u16 LE 0x8000|length, bytes), then one frame per input report (u16 LE length, the report as
  hidapi returned it, report ID byte first when the descriptor uses IDs). On open, each sensor is
  asked for "all events" reporting and D0 power where it offers them, and for `interval_ms`.
- Vendor raw HID (`dialect_hint = None`): each input report carries stream bytes of any dialect.
  Framing `length` (default): after the report ID (when the descriptor uses IDs), byte 0 is the
  count of valid bytes that follow; the rest is padding. Framing `none`: the whole report is data.
  write() frames bytes the same way into output reports.

The device object is hidapi's `hid.device`; tests inject a fake with the same methods through
`device_factory` and `enumerate_fn`.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import Any, Callable
from urllib.parse import quote, unquote

from firmware_protocol import hid_sensor as hs
from firmware_protocol.errors import DecodeError
from studio.transports import split_url
from studio.transports.base import TransportClosed, TransportError, TransportInfo

SENSOR_USAGE_PAGE = 0x20
VENDOR_USAGE_PAGE_MIN = 0xFF00
DEFAULT_REPORT_BYTES = 64

UDEV_HINT = (
    'add a udev rule, e.g. /etc/udev/rules.d/70-studio-hid.rules with '
    'KERNEL=="hidraw*", ATTRS{idVendor}=="%04x", ATTRS{idProduct}=="%04x", MODE="0660", TAG+="uaccess" '
    "then `sudo udevadm control --reload && sudo udevadm trigger` and replug"
)

_OPTIONS = {"mode", "interval_ms", "configure", "framing", "descriptor", "report_ids"}


@dataclass(frozen=True, slots=True)
class HidUrl:
    vid: int
    pid: int
    serial: str | None
    mode: str
    """auto, sensor or raw."""
    interval_ms: float | None
    configure: bool
    framing: str
    """length or none (raw mode only)."""
    descriptor_file: str | None
    report_ids: bool | None
    """raw mode without a descriptor: whether reports start with a report ID byte."""


def _hex16(text: str, what: str, url: str) -> int:
    t = text[2:] if text[:2].lower() == "0x" else text
    try:
        value = int(t, 16)
    except ValueError:
        raise TransportError(f"{url}: {what} {text!r} is not a hex number (hid://VID:PID, e.g. hid://1fc9:0094)") from None
    if not 0 <= value <= 0xFFFF:
        raise TransportError(f"{url}: {what} {text!r} does not fit in 16 bits")
    return value


def parse_hid_url(url: str) -> HidUrl:
    """The parts of a hid:// URL; TransportError with the reason when it is malformed."""
    if not url.startswith("hid://"):
        raise TransportError(f"{url}: not a hid:// URL")
    location, query = split_url(url)
    ids, _, serial = location.partition("/")
    vid_text, sep, pid_text = ids.partition(":")
    if not sep or not vid_text or not pid_text:
        raise TransportError(f"{url}: expected hid://VID:PID[/SERIAL], e.g. hid://1fc9:0094")
    unknown = set(query) - _OPTIONS
    if unknown:
        raise TransportError(f"{url}: unknown hid option(s) {', '.join(sorted(unknown))}; "
                             f"known: {', '.join(sorted(_OPTIONS))}")
    mode = query.get("mode", "auto")
    if mode not in ("auto", "sensor", "raw"):
        raise TransportError(f"{url}: mode must be auto, sensor or raw")
    framing = query.get("framing", "length")
    if framing not in ("length", "none"):
        raise TransportError(f"{url}: framing must be length or none")
    interval_ms = None
    if "interval_ms" in query:
        try:
            interval_ms = float(query["interval_ms"])
        except ValueError:
            interval_ms = -1.0
        if not interval_ms >= 0:
            raise TransportError(f"{url}: interval_ms must be a number of milliseconds >= 0")
    flags = {}
    for key in ("configure", "report_ids"):
        if key in query:
            if query[key] not in ("0", "1"):
                raise TransportError(f"{url}: {key} must be 0 or 1")
            flags[key] = query[key] == "1"
    return HidUrl(
        vid=_hex16(vid_text, "VID", url), pid=_hex16(pid_text, "PID", url),
        serial=unquote(serial) if serial else None, mode=mode, interval_ms=interval_ms,
        configure=flags.get("configure", True), framing=framing,
        descriptor_file=query.get("descriptor") or None, report_ids=flags.get("report_ids"),
    )


def hid_url(vid: int, pid: int, serial: str | None = None, mode: str | None = None) -> str:
    """The hid:// URL for a device (the form `studio ports` prints)."""
    url = f"hid://{vid:04x}:{pid:04x}"
    if serial:
        url += "/" + quote(serial, safe="")
    if mode:
        url += f"?mode={mode}"
    return url


def _kind_of(entry: dict[str, Any]) -> str | None:
    page = int(entry.get("usage_page") or 0)
    if page == SENSOR_USAGE_PAGE:
        return "hid-sensor"
    if page >= VENDOR_USAGE_PAGE_MIN:
        return "hid-raw"
    return None  # keyboards, mice, consumer controls, ...: not boards


def _default_enumerate(vid: int = 0, pid: int = 0) -> list[dict[str, Any]]:
    import hid  # deferred: a missing libhidapi must not break `studio ports` for serial users

    return list(hid.enumerate(vid, pid))


def _default_device() -> Any:
    import hid

    return hid.device()


def list_hid_devices(enumerate_fn: Callable[..., list[dict[str, Any]]] | None = None) -> list[TransportInfo]:
    """HID sensor hubs and vendor raw HID interfaces present now (keyboards and mice skipped).

    One entry per (device, kind). A device offering both kinds gets `?mode=` in its URLs so each
    URL opens the interface it describes.
    """
    try:
        entries = (enumerate_fn or _default_enumerate)()
    except (ImportError, OSError):
        return []
    seen: dict[tuple[int, int, str, str], dict[str, Any]] = {}
    for e in entries:
        kind = _kind_of(e)
        if kind is None:
            continue
        key = (int(e.get("vendor_id") or 0), int(e.get("product_id") or 0), e.get("serial_number") or "", kind)
        seen.setdefault(key, e)
    kinds_per_device: dict[tuple[int, int, str], set[str]] = {}
    for vid, pid, serial, kind in seen:
        kinds_per_device.setdefault((vid, pid, serial), set()).add(kind)
    out = []
    for (vid, pid, serial, kind), e in seen.items():
        both = len(kinds_per_device[(vid, pid, serial)]) > 1
        mode = ("sensor" if kind == "hid-sensor" else "raw") if both else None
        name = " ".join(s for s in (e.get("manufacturer_string"), e.get("product_string")) if s) or "HID device"
        label = "HID sensor hub" if kind == "hid-sensor" else "vendor raw HID"
        out.append(TransportInfo(
            url=hid_url(vid, pid, serial or None, mode), kind=kind, description=f"{name} ({label})",
            vid=vid, pid=pid, serial_number=serial or None,
            extra={"path": e.get("path"), "usage_page": e.get("usage_page"), "usage": e.get("usage"),
                   "interface_number": e.get("interface_number")},
        ))
    return out


def _node_access(path: str) -> bool | None:
    """Whether this user may read and write a /dev node (None: not a device node we can check)."""
    if not path.startswith("/dev/") or not os.path.exists(path):
        return None
    return os.access(path, os.R_OK | os.W_OK)


def _explain_open_failure(spec: HidUrl, entry: dict[str, Any] | None, exc: Exception) -> str:
    ident = f"{spec.vid:04x}:{spec.pid:04x}" + (f"/{spec.serial}" if spec.serial else "")
    path = entry.get("path") if entry else None
    if isinstance(path, (bytes, bytearray)):
        path = path.decode("utf-8", "replace")
    if path and _node_access(str(path)) is False:
        return f"permission denied on {path} (HID {ident}): " + UDEV_HINT % (spec.vid, spec.pid)
    text = str(exc) or type(exc).__name__
    hint = ("another program may hold it open exclusively (the NXP Toolbox, a browser WebHID tab, "
            "another studio)")
    if sys.platform.startswith("linux"):
        hint += "; or permission is missing: " + UDEV_HINT % (spec.vid, spec.pid)
    return f"HID device {ident} is present but could not be opened ({text}): {hint}"


class HidTransport:
    """One HID interface as a byte pipe (see the module docstring for both framings)."""

    def __init__(
        self,
        url: str,
        device_factory: Callable[[], Any] | None = None,
        enumerate_fn: Callable[..., list[dict[str, Any]]] | None = None,
    ) -> None:
        self.spec = parse_hid_url(url)
        self.url = url
        self.warnings: list[str] = []
        """Things that did not stop the open (a sensor that refused a feature report...)."""
        self.stats: dict[str, int] = {"reports": 0, "framing_errors": 0, "bytes": 0}
        self._closed = False
        self._failure: TransportClosed | None = None
        self._pending = bytearray()
        spec = self.spec
        entry = self._choose_entry(enumerate_fn)
        factory = device_factory or _default_device
        try:
            self._dev = factory()
        except ImportError as exc:
            raise TransportError(f"hidapi is not available ({exc}); install the hidapi package") from None
        try:
            path = entry.get("path") if entry else None
            if path:
                self._dev.open_path(path)
            else:
                self._dev.open(spec.vid, spec.pid, spec.serial)
        except (OSError, IOError, ValueError) as exc:
            raise TransportError(_explain_open_failure(spec, entry, exc)) from None
        try:
            self.descriptor = self._load_descriptor()
            self.view = hs.parse_descriptor(self.descriptor) if self.descriptor else None
            self.mode = self._decide_mode(entry)
            self._dev.set_nonblocking(1)
            if self.mode == "sensor":
                if self.descriptor is None:
                    raise TransportError(
                        f"HID sensor device {spec.vid:04x}:{spec.pid:04x} gave no report descriptor (hidapi "
                        f"older than 0.14?); save it (e.g. from /sys/class/hidraw/*/device/report_descriptor) "
                        f"and pass ?descriptor=FILE")
                if spec.configure:
                    self._configure_sensors()
                self._pending += hs.frame_descriptor(self.descriptor)
        except BaseException:
            self._close_device()
            raise
        self.dialect_hint: str | None = "hid" if self.mode == "sensor" else None
        self.info = self._make_info(entry)
        self._read_len = max(DEFAULT_REPORT_BYTES, self._max_input_bytes() + 1)

    # ------------------------------------------------------------------ opening
    def _choose_entry(self, enumerate_fn) -> dict[str, Any] | None:
        spec = self.spec
        try:
            entries = (enumerate_fn or _default_enumerate)(spec.vid, spec.pid)
        except ImportError as exc:
            raise TransportError(f"hidapi is not available ({exc}); install the hidapi package") from None
        except OSError:
            return None  # enumeration failed: let open(vid, pid, serial) try and explain
        entries = [e for e in entries if int(e.get("vendor_id") or 0) == spec.vid
                   and int(e.get("product_id") or 0) == spec.pid
                   and (spec.serial is None or (e.get("serial_number") or "") == spec.serial)]
        if not entries:
            ident = f"{spec.vid:04x}:{spec.pid:04x}" + (f" with serial {spec.serial!r}" if spec.serial else "")
            raise TransportError(f"no HID device {ident} is connected (`studio ports` lists the HID devices present)")
        wanted = {"sensor": ["hid-sensor"], "raw": ["hid-raw"], "auto": ["hid-sensor", "hid-raw"]}[spec.mode]
        for kind in wanted:
            for e in entries:
                if _kind_of(e) == kind:
                    return e
        if spec.mode != "auto" and any(_kind_of(e) for e in entries):
            raise TransportError(f"HID device {spec.vid:04x}:{spec.pid:04x} has no {spec.mode} interface; "
                                 f"it offers: " + ", ".join(sorted({str(_kind_of(e)) for e in entries if _kind_of(e)})))
        return entries[0]  # usage pages unknown (old backends): the descriptor decides

    def _load_descriptor(self) -> bytes | None:
        if self.spec.descriptor_file:
            from studio.dialects.hid import read_descriptor_file

            try:
                return read_descriptor_file(self.spec.descriptor_file)
            except (OSError, ValueError) as exc:
                raise TransportError(f"cannot read the descriptor file: {exc}") from None
        getter = getattr(self._dev, "get_report_descriptor", None)
        if getter is None:
            return None
        try:
            data = bytes(getter())
        except (OSError, IOError, ValueError, TypeError, AttributeError):
            return None
        return data or None

    def _decide_mode(self, entry: dict[str, Any] | None) -> str:
        if self.spec.mode != "auto":
            return self.spec.mode
        if self.view is not None:
            return "sensor" if self.view.is_sensor_device else "raw"
        return "sensor" if entry is not None and _kind_of(entry) == "hid-sensor" else "raw"

    def _configure_sensors(self) -> None:
        """All-events reporting, D0 power and the report interval, per sensor, where offered."""
        assert self.view is not None
        for sensor in self.view.sensors:
            updates = hs.feature_updates(sensor, interval_ms=self.spec.interval_ms, start_reporting=True)
            if not updates:
                continue
            if self.spec.interval_ms is not None and hs.REPORT_INTERVAL not in updates:
                self.warnings.append(f"{sensor.kind} (0x{sensor.usage:02X}) has no report interval feature")
            problem = self._write_features(sensor, updates)
            if problem:
                self.warnings.append(f"{sensor.kind} (0x{sensor.usage:02X}): {problem}")

    def _write_features(self, sensor: hs.HidSensor, updates: dict[int, float | int]) -> str | None:
        assert self.view is not None
        by_report: dict[int | None, dict[int, float | int]] = {}
        for usage, value in updates.items():
            f = sensor.field_for(usage, "feature")
            if f is not None:
                by_report.setdefault(f.report_id, {})[usage] = value
        for rid, values in by_report.items():
            size = self.view.report_bytes("feature", rid) + 1
            try:
                current = bytes(self._dev.get_feature_report(rid or 0, size))
            except (OSError, IOError, ValueError) as exc:
                return f"get_feature_report({rid}) failed: {exc}"
            if not self.view.uses_report_ids:
                current = current[1:] if len(current) == size else current
            report = hs.build_feature_report(self.view, rid, current, values)
            if isinstance(report, DecodeError):
                return report.detail
            if not self.view.uses_report_ids:
                report = b"\x00" + report  # hidapi: report number 0 first for unnumbered reports
            try:
                sent = self._dev.send_feature_report(list(report))
            except (OSError, IOError, ValueError) as exc:
                return f"send_feature_report({rid}) failed: {exc}"
            if isinstance(sent, int) and sent < 0:
                return f"send_feature_report({rid}) was refused"
        return None

    def set_report_interval(self, interval_ms: float) -> list[str]:
        """Sets every sensor's report interval; returns the problems (empty when all took it)."""
        if self.mode != "sensor" or self.view is None:
            return ["not a HID sensor device"]
        problems = []
        for sensor in self.view.sensors:
            updates = hs.feature_updates(sensor, interval_ms=interval_ms)
            if not updates:
                continue
            problem = self._write_features(sensor, updates)
            if problem:
                problems.append(f"{sensor.kind}: {problem}")
        return problems

    def _make_info(self, entry: dict[str, Any] | None) -> TransportInfo:
        spec = self.spec

        def text(getter: str, key: str) -> str:
            value = entry.get(key) if entry else None
            if not value:
                try:
                    value = getattr(self._dev, getter)()
                except (OSError, IOError, ValueError, AttributeError):
                    value = None
            return value or ""

        name = " ".join(s for s in (text("get_manufacturer_string", "manufacturer_string"),
                                    text("get_product_string", "product_string")) if s) or "HID device"
        serial = text("get_serial_number_string", "serial_number") or spec.serial
        extra: dict[str, Any] = {"mode": self.mode}
        if self.descriptor:
            extra["hid_descriptor_hex"] = self.descriptor.hex()
        if entry:
            extra["path"] = entry.get("path")
        return TransportInfo(url=self.url, kind="hid-sensor" if self.mode == "sensor" else "hid-raw",
                             description=name, vid=spec.vid, pid=spec.pid, serial_number=serial or None, extra=extra)

    def _max_input_bytes(self) -> int:
        if self.view is None:
            return 0
        return max((self.view.report_bytes("input", r) for r in self.view.report_ids("input")), default=0)

    def _uses_ids(self) -> bool:
        if self.view is not None:
            return self.view.uses_report_ids
        return bool(self.spec.report_ids)

    # ------------------------------------------------------------------ the byte pipe
    def read(self, max_bytes: int = 4096, timeout_s: float = 0.1) -> bytes:
        if self._closed and self._failure is None:
            raise TransportClosed(f"{self.url} is closed")
        if self._failure is not None and not self._pending:
            raise self._failure
        timeout_ms = max(1, int(round(timeout_s * 1000))) if timeout_s > 0 else 0
        first = True
        while len(self._pending) < max_bytes and self._failure is None:
            report = self._read_report(timeout_ms if first and not self._pending else 0)
            first = False
            if not report:
                break
            self._pending += self._unwrap(report)
        if self._failure is not None and not self._pending:
            raise self._failure
        out = bytes(self._pending[:max_bytes])
        del self._pending[:max_bytes]
        self.stats["bytes"] += len(out)
        return out

    def _read_report(self, timeout_ms: int) -> bytes:
        try:
            data = self._dev.read(self._read_len, timeout_ms) if timeout_ms > 0 else self._dev.read(self._read_len)
        except (OSError, IOError, ValueError) as exc:
            # hidapi raises OSError("read error") on unplug; bytes already read this call are still returned
            self._close_device()
            self._failure = TransportClosed(f"HID device {self.spec.vid:04x}:{self.spec.pid:04x} went away ({exc})")
            return b""
        if data is None:
            return b""
        return bytes(data)

    def _unwrap(self, report: bytes) -> bytes:
        self.stats["reports"] += 1
        if self.mode == "sensor":
            return hs.frame_report(report)
        payload = report[1:] if self._uses_ids() else report
        if self.spec.framing == "none":
            return payload
        if not payload:
            self.stats["framing_errors"] += 1
            return b""
        n = payload[0]
        if n > len(payload) - 1:
            self.stats["framing_errors"] += 1
            n = len(payload) - 1  # keep what is there: a short report still carries bytes
        return payload[1:1 + n]

    def write(self, data: bytes) -> None:
        if self._closed:
            raise TransportClosed(f"{self.url} is closed")
        if self.mode == "sensor":
            raise TransportError("HID sensor devices take feature reports, not stream writes "
                                 "(use set_report_interval)")
        rid, size = self._output_report()
        if self.spec.framing == "length":
            step = min(size - 1, 255)
            chunks = [data[i:i + step] for i in range(0, len(data), step)]
            reports = [bytes([len(c)]) + c + bytes(size - 1 - len(c)) for c in chunks]
        else:
            reports = [data[i:i + size].ljust(size, b"\x00") for i in range(0, len(data), size)]
        for body in reports:
            try:
                sent = self._dev.write(list(bytes([rid]) + body))
            except (OSError, IOError, ValueError) as exc:
                self._close_device()
                raise TransportClosed(f"HID device went away during a write ({exc})") from None
            if isinstance(sent, int) and sent < 0:
                raise TransportError(f"the HID device refused an output report ({self._device_error()})")

    def _output_report(self) -> tuple[int, int]:
        """(report ID byte, data bytes per output report)."""
        if self.view is not None:
            ids = self.view.report_ids("output")
            if ids:
                rid = ids[0]
                return (rid or 0), max(2, self.view.report_bytes("output", rid))
        return 0, DEFAULT_REPORT_BYTES

    def _device_error(self) -> str:
        try:
            return str(self._dev.error())
        except Exception:  # diagnostics only: never mask the original failure
            return "no detail"

    def _close_device(self) -> None:
        self._closed = True
        try:
            self._dev.close()
        except Exception:  # already gone (unplugged): closing is best effort
            pass

    def close(self) -> None:
        if not self._closed:
            self._close_device()


def read_device_descriptor(
    url: str,
    device_factory: Callable[[], Any] | None = None,
    enumerate_fn: Callable[..., list[dict[str, Any]]] | None = None,
) -> bytes:
    """The report descriptor of the device at `url` (nothing is configured); TransportError otherwise."""
    parse_hid_url(url)  # a malformed URL fails here, before anything is opened
    sep = "&" if "?" in url else "?"
    transport = HidTransport(f"{url}{sep}configure=0", device_factory=device_factory, enumerate_fn=enumerate_fn)
    try:
        if not transport.descriptor:
            raise TransportError(f"{url}: the device gave no report descriptor (hidapi older than 0.14?)")
        return transport.descriptor
    finally:
        transport.close()


__all__ = ["HidTransport", "HidUrl", "hid_url", "list_hid_devices", "parse_hid_url", "read_device_descriptor",
           "UDEV_HINT"]
