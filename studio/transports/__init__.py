"""Transports by URL: `open_transport(url)` and `list_devices()` (serial, HID, sim, replay).

URL forms (DESIGN.md): serial:///dev/ttyACM0?baud=115200 or a bare /dev/ttyACM0 or COM3;
hid://VID:PID[/SERIAL]; sim://?profile=NAME&seed=N&rate=HZ&dialect=native|nxp|motioncal;
replay://FILE?speed=1|max.
"""

from __future__ import annotations

import importlib
import re
from urllib.parse import parse_qs, urlsplit

from studio.transports.base import Transport, TransportClosed, TransportError, TransportInfo

__all__ = ["Transport", "TransportClosed", "TransportError", "TransportInfo", "open_transport", "list_devices",
           "split_url"]

SCHEMES: dict[str, str] = {
    "serial": "studio.transports.serial:SerialTransport",
    "hid": "studio.transports.hid:HidTransport",
    "sim": "studio.transports.sim:SimTransport",
    "replay": "studio.transports.replay:ReplayTransport",
}

_BARE_SERIAL = re.compile(r"^(/|COM\d+$|\\\\\.\\)", re.IGNORECASE)
r"""An absolute path (/dev/ttyACM0, /dev/serial/by-id/...), COM3, or \\.\COM12 is a serial port."""


def scheme_of(url: str) -> str:
    """The transport scheme of `url`; bare serial paths and COM ports are `serial`."""
    if _BARE_SERIAL.match(url):
        return "serial"
    scheme = urlsplit(url).scheme
    if scheme not in SCHEMES:
        raise TransportError(
            f"cannot open {url!r}: unknown scheme {scheme!r}; use one of "
            + ", ".join(f"{s}://" for s in SCHEMES)
            + " or a serial port path"
        )
    return scheme


def split_url(url: str) -> tuple[str, dict[str, str]]:
    """(location, query) of a device URL; each query key keeps its last value."""
    parts = urlsplit(url)
    location = (parts.netloc + parts.path) if parts.scheme else url
    query = {k: v[-1] for k, v in parse_qs(parts.query, keep_blank_values=True).items()}
    return location, query


def open_transport(url: str) -> Transport:
    """Opens the transport named by `url`; raises TransportError with a plain-language reason."""
    scheme = scheme_of(url)
    module_name, _, class_name = SCHEMES[scheme].partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise TransportError(f"the {scheme}:// transport is not available in this build ({exc})") from exc
    return getattr(module, class_name)(url)


def list_devices() -> list[TransportInfo]:
    """Every device the studio can open now: serial ports, HID devices, and always `sim://`."""
    found: list[TransportInfo] = []
    for module_name, func in (("studio.transports.serial", "list_serial_ports"),
                              ("studio.transports.hid", "list_hid_devices")):
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError:
            continue
        try:
            found.extend(getattr(module, func)())
        except Exception as exc:  # a broken backend must not hide the others
            found.append(TransportInfo(url="", kind="error", description=f"{module_name}: {exc}"))
    found = [d for d in found if d.kind != "error"]
    found.append(TransportInfo(url="sim://", kind="sim", description="Simulated board (tumbling, all sensors)"))
    return found
