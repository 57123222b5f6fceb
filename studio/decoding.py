"""A source opened for `studio decode`: a recording, a raw byte file, HID report hex or a live device, as the
stream of its decoder's items (samples, board info, events, decode errors) and the closing stats object."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from studio.errors import StudioError


@dataclass(frozen=True, slots=True)
class DecodeOptions:
    """What to decode and how."""

    source: str
    """Recording (.sfr), raw byte file, HID report hex file (with `hid_descriptor`) or device URL."""
    dialect: str = "auto"
    """Wire protocol: auto, native, nxp, motioncal or hid (default auto: detected, or the recording's)."""
    hid_descriptor: str | None = None
    """HID report descriptor file; `source` is then hex text, one input report per line (default None)."""
    duration_s: float = 10.0
    """How long a live device is read, s (default 10)."""


@dataclass(frozen=True, slots=True)
class OpenedSource:
    """The decoded items of a source, read as they are iterated."""

    items: Iterator
    """The decoder's items; a read failure part way raises `StudioError`. Close it to end the read."""
    decoder: object
    report: list | None
    """Receives a recording reader's `ReadReport` once reading ends (None for other sources)."""


def open_source(options: DecodeOptions) -> OpenedSource:
    """The source of `options`, opened; `StudioError` when it is not one (or cannot be opened)."""
    from studio.transports import scheme_of
    from studio.transports.base import TransportError

    source = Path(options.source)
    report: list | None = None
    try:
        if options.hid_descriptor:
            if options.dialect not in ("hid", "auto"):
                raise StudioError("--hid-descriptor goes with --dialect hid")
            items, decoder = _items_from_hid(source, options.hid_descriptor)
        elif source.is_dir():
            raise StudioError(f"{options.source} is a folder, not a recording or raw byte file")
        elif source.exists():
            items, decoder, report = _items_from_file(source, options.dialect)
        else:
            try:
                scheme_of(options.source)
            except TransportError:
                raise StudioError(f"{options.source}: no such file, and not a device URL") from None
            items, decoder = _items_from_device(options.source, options.dialect, options.duration_s)
    except (OSError, ValueError, TransportError) as exc:
        raise StudioError(str(exc)) from exc
    return OpenedSource(_guarded(items, options.source), decoder, report)


def _recording_dialect(path: Path) -> str:
    """The dialect a recording's header names, or "auto" when the header does not say (or is unreadable)."""
    from studio.recording import read_header

    try:
        header = read_header(path)
    except ValueError:  # a header record that is intact but not JSON: decode the data all the same
        return "auto"
    dialect = header.get("dialect") if isinstance(header, dict) else None
    return dialect if isinstance(dialect, str) and dialect else "auto"


def _items_from_file(path: Path, dialect: str) -> tuple[Iterator, object, list | None]:
    """(items, decoder, report): `report` receives the recording reader's `ReadReport` once reading ends
    (None for a raw-byte file, which has no records to lose)."""
    from studio.device import decoder_for
    from studio.recording import is_recording, iter_file_chunks

    report: list | None = [] if is_recording(path) else None
    if dialect == "auto" and report is not None:
        dialect = _recording_dialect(path)
    decoder = decoder_for(dialect, for_samples=False)

    def gen():
        chunks = iter_file_chunks(path, report)
        try:
            for host_t_s, chunk in chunks:
                yield from decoder.feed(chunk, host_t_s)
        finally:
            chunks.close()  # stopped at --limit: the report then covers what was read
        if hasattr(decoder, "flush"):
            yield from decoder.flush()  # a stream shorter than the detection window is decided here

    return gen(), decoder, report


def _items_from_hid(path: Path, descriptor_path: str) -> tuple[Iterator, object]:
    from studio.dialects.hid import HidDecoder, parse_hex_reports, read_descriptor_file

    decoder = HidDecoder(descriptor=read_descriptor_file(descriptor_path))
    reports = parse_hex_reports(path.read_text(encoding="utf-8", errors="replace"))

    def gen():
        for report in reports:
            yield from decoder.feed_report(report, None)

    return gen(), decoder


def _items_from_device(url: str, dialect: str, duration_s: float) -> tuple[Iterator, object]:
    from studio.device import Device
    from studio.transports.base import TransportClosed

    from studio.device import decoder_for
    from studio.transports import open_transport

    transport = open_transport(url)
    device = Device(transport, decoder_for(None if dialect == "auto" else dialect, transport, for_samples=False))

    def gen():
        deadline = time.monotonic() + duration_s
        try:
            while time.monotonic() < deadline:
                try:
                    yield from device.poll(0.05)
                except TransportClosed:
                    return
        finally:
            device.close()

    return gen(), device.decoder


def _guarded(items: Iterator, source: str) -> Iterator:
    """`items`, with a read failure part way (a file or a device going away) turned into `StudioError`."""
    from studio.transports.base import TransportError

    try:
        yield from items
    except (OSError, TransportError) as exc:
        raise StudioError(f"cannot read {source}: {exc}") from exc


def stats_line(decoder, count: int, dialect: str, report: list | None) -> dict:
    """The closing `stats` object: the decoder's counters and, for a recording, the reader's damage.

    `errors` counts both, so a recording with damaged stretches never says 0: `damaged_records` is the
    number of stretches the recording reader skipped, `damaged_bytes` their size (as `studio export` says).
    """
    stats = dict(decoder.stats())
    stats.setdefault("dialect", getattr(decoder, "dialect", dialect))
    line = {"kind": "stats", "dialect": stats.pop("dialect"), "bytes": stats.pop("bytes", 0),
            "messages": stats.pop("messages", count), "errors": stats.pop("errors", 0)}
    if report is not None:
        damaged_bytes = sum(r.damaged_bytes for r in report)
        damaged_records = sum(r.damaged_records for r in report)
        line["errors"] += damaged_records
        line["damaged_bytes"] = damaged_bytes
        line["damaged_records"] = damaged_records
    return {**line, **stats}
