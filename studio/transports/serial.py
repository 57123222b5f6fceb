"""serial:// — boards on a UART or USB-CDC port, through pyserial.

URL: serial:///dev/ttyACM0?baud=115200&parity=N&stopbits=1&bytesize=8&rtscts=0&xonxoff=0&dsrdtr=0,
or a bare /dev/ttyACM0 or COM3 (115200 8N1 by default). Errors name the cause a user can fix:
a missing port, a port held by another program, or missing permissions.
"""

from __future__ import annotations

import errno
import os
import time

import serial
import serial.tools.list_ports

from studio.transports import split_url
from studio.transports.base import TransportClosed, TransportError, TransportInfo

_PARITY = {"N": serial.PARITY_NONE, "E": serial.PARITY_EVEN, "O": serial.PARITY_ODD,
           "M": serial.PARITY_MARK, "S": serial.PARITY_SPACE}
_BOOL = {"1": True, "0": False, "true": True, "false": False, "on": True, "off": False, "yes": True, "no": False}


def parse_serial_url(url: str) -> tuple[str, dict]:
    """(port path, pyserial keyword arguments) from a serial URL; TransportError on bad options."""
    location, query = split_url(url)
    path = location if url.startswith("serial://") else url.split("?", 1)[0]
    if not path:
        raise TransportError("serial:// needs a port, e.g. serial:///dev/ttyACM0 or COM3")
    unknown = set(query) - {"baud", "parity", "stopbits", "bytesize", "rtscts", "xonxoff", "dsrdtr"}
    if unknown:
        raise TransportError(f"{url}: unknown serial option(s) {', '.join(sorted(unknown))}")
    kwargs: dict = {}
    try:
        kwargs["baudrate"] = int(query.get("baud", "115200"))
        kwargs["bytesize"] = int(query.get("bytesize", "8"))
        kwargs["stopbits"] = float(query.get("stopbits", "1"))
    except ValueError as exc:
        raise TransportError(f"{url}: {exc}") from None
    if kwargs["stopbits"] in (1.0, 2.0):
        kwargs["stopbits"] = int(kwargs["stopbits"])
    parity = query.get("parity", "N").upper()[:1]
    if parity not in _PARITY:
        raise TransportError(f"{url}: parity must be one of N, E, O, M, S")
    kwargs["parity"] = _PARITY[parity]
    for key in ("rtscts", "xonxoff", "dsrdtr"):
        value = query.get(key, "0").lower()
        if value not in _BOOL:
            raise TransportError(f"{url}: {key} must be 0 or 1")
        kwargs[key] = _BOOL[value]
    return path, kwargs


def explain_open_error(path: str, exc: Exception) -> str:
    """A sentence a user can act on, for a failed open of `path`."""
    err = getattr(exc, "errno", None)
    text = str(exc)
    if err == errno.ENOENT or "No such file" in text or "could not open port" in text and not os.path.exists(path):
        return f"{path} does not exist (is the board plugged in? see `studio ports`)"
    if err == errno.EACCES or "Permission denied" in text:
        return (f"permission denied on {path}: add your user to the 'dialout' group "
                f"(sudo usermod -aG dialout $USER, then log in again) or fix the udev rule")
    if err == errno.EBUSY or "busy" in text.lower() or "exclusively lock" in text:
        return f"{path} is busy: another program (a serial monitor, MotionCal, the NXP Toolbox) has it open"
    return f"cannot open {path}: {text}"


class SerialTransport:
    """A pyserial port in non-blocking-ish mode: read() waits at most `timeout_s`."""

    dialect_hint = None

    def __init__(self, url: str) -> None:
        self.path, self.options = parse_serial_url(url)
        try:
            # exclusive=True: a second studio (or another tool) on the same port is an error, not a data race.
            self._port = serial.Serial(self.path, timeout=0, exclusive=True, **self.options)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise TransportError(explain_open_error(self.path, exc)) from None
        usb = _usb_identity(self.path)
        self.info = TransportInfo(url=url, kind="serial", description=f"{self.path} @ {self.options['baudrate']} baud",
                                  vid=usb.vid if usb else None, pid=usb.pid if usb else None,
                                  serial_number=usb.serial_number if usb else None)

    def read(self, max_bytes: int = 4096, timeout_s: float = 0.1) -> bytes:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                waiting = self._port.in_waiting
                data = self._port.read(min(max_bytes, max(1, waiting)))
            except (serial.SerialException, OSError, TypeError) as exc:
                # pyserial reports an unplugged USB-CDC port as "device reports readiness to read but
                # returned no data" or EIO; either way the link is gone.
                raise TransportClosed(f"{self.path} went away ({exc})") from None
            if data:
                return data
            if not os.path.exists(self.path) and not self.path.upper().startswith("COM"):
                raise TransportClosed(f"{self.path} went away")
            now = time.monotonic()
            if now >= deadline:
                return b""
            time.sleep(min(0.002, deadline - now))

    def write(self, data: bytes) -> None:
        try:
            self._port.write(data)
            self._port.flush()
        except (serial.SerialException, OSError) as exc:
            raise TransportClosed(f"{self.path}: write failed ({exc})") from None

    def close(self) -> None:
        try:
            self._port.close()
        except (serial.SerialException, OSError):
            pass


def _usb_identity(path: str):
    """The pyserial port info of `path` (following symlinks such as /dev/serial/by-id/...), or None."""
    real = os.path.realpath(path)
    for p in serial.tools.list_ports.comports():
        if os.path.realpath(p.device) == real or p.device == path:
            return p if p.vid is not None else None
    return None


def same_board_url(url: str, vid: int | None, pid: int | None, serial_number: str | None,
                   ports: list[TransportInfo] | None = None) -> str | None:
    """The URL of the port where the USB board (vid, pid, serial) is now, with `url`'s options; None if absent.

    A replugged USB-CDC board may come back as /dev/ttyACM1 instead of /dev/ttyACM0: matching its
    identity lets a session resume on it.
    """
    if vid is None or pid is None:
        return None
    for info in ports if ports is not None else list_serial_ports():
        if (info.vid, info.pid) == (vid, pid) and (serial_number is None or info.serial_number == serial_number):
            query = url.split("?", 1)[1] if "?" in url else ""
            return info.url + (f"?{query}" if query else "")
    return None


def list_serial_ports() -> list[TransportInfo]:
    ports = []
    for p in sorted(serial.tools.list_ports.comports(), key=lambda p: p.device):
        if p.vid is None and p.device.startswith("/dev/ttyS"):
            continue  # legacy on-board UART stubs: never a sensor board, and there are 32 of them
        desc = " ".join(x for x in (p.manufacturer, p.product or p.description) if x and x != "n/a")
        ports.append(TransportInfo(url=f"serial://{p.device}", kind="serial", description=desc or p.device,
                                   vid=p.vid, pid=p.pid, serial_number=p.serial_number))
    return ports
