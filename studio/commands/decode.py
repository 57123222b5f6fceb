"""`studio decode SOURCE`: decode a recording, a raw byte file or a live device into JSONL or CSV."""

from __future__ import annotations

import argparse
import json
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from studio.cli import fail

NAME = "decode"
HELP = "Decode a recording, a raw byte file or a device URL into JSON lines (or studio CSV samples)."
OUTPUTS = ("output",)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", help="recording (.sfr), raw byte file, HID report hex file, or device URL")
    p.add_argument("--dialect", default="auto", choices=("auto", "native", "nxp", "motioncal", "hid"),
                   help="wire protocol (default: auto-detect; hid needs --hid-descriptor)")
    p.add_argument("--format", default="jsonl", choices=("jsonl", "csv"), help="output format (default jsonl)")
    p.add_argument("--limit", type=int, default=None, help="stop after N decoded messages")
    p.add_argument("--duration", type=float, default=10.0, help="seconds to read from a live device (default 10)")
    p.add_argument("--hid-descriptor", metavar="DESC",
                   help="HID report descriptor file (binary or hex): SOURCE is then hex text, one input report per "
                        "line (report ID first when the descriptor uses IDs). Recordings of hid:// carry their own.")
    p.add_argument("-o", "--output", help="write here instead of stdout ('-' = stdout)")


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


class _SourceFailed(Exception):
    """Reading the source failed part way; the message is one line for people."""


def _guarded(items: Iterator, source: str) -> Iterator:
    """`items`, with a read failure part way (a file or a device going away) turned into `_SourceFailed`."""
    from studio.transports.base import TransportError

    try:
        yield from items
    except (OSError, TransportError) as exc:
        raise _SourceFailed(f"cannot read {source}: {exc}") from exc


@contextmanager
def _output(path: str | None):
    """The text stream to write to: stdout for no -o (or "-"), else an `OutputFile` (gone again on failure)."""
    from studio.commands._output import STDOUT, OutputFile

    if path is None or path == STDOUT:
        yield sys.stdout
        return
    with OutputFile(path) as f:
        yield f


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


def run(args: argparse.Namespace) -> int:
    from firmware_protocol.errors import DecodeError
    from studio.samples import Sample
    from studio.sources import write_csv_samples
    from studio.transports import scheme_of
    from studio.transports.base import TransportError

    source = Path(args.source)
    report: list | None = None
    try:
        if args.hid_descriptor:
            if args.dialect not in ("hid", "auto"):
                return fail("--hid-descriptor goes with --dialect hid")
            items, decoder = _items_from_hid(source, args.hid_descriptor)
        elif source.is_dir():
            return fail(f"{args.source} is a folder, not a recording or raw byte file")
        elif source.exists():
            items, decoder, report = _items_from_file(source, args.dialect)
        else:
            try:
                scheme_of(args.source)
            except TransportError:
                return fail(f"{args.source}: no such file, and not a device URL")
            items, decoder = _items_from_device(args.source, args.dialect, args.duration)
    except (OSError, ValueError, TransportError) as exc:
        return fail(str(exc))

    items = _guarded(items, args.source)
    count = 0
    try:
        with _output(args.output) as out:
            if args.format == "csv":
                def samples():
                    nonlocal count
                    for item in items:
                        if args.limit is not None and count >= args.limit:
                            return
                        if isinstance(item, Sample):
                            count += 1
                            yield item
                write_csv_samples(samples(), out)
                items.close()
                stats = stats_line(decoder, count, args.dialect, report)
            else:
                for item in items:
                    if args.limit is not None and count >= args.limit:
                        break
                    if not isinstance(item, DecodeError):
                        count += 1
                    out.write(json.dumps(item.to_json()) + "\n")
                items.close()  # ends the read (and a device), so the recording reader's report is in
                stats = stats_line(decoder, count, args.dialect, report)
                out.write(json.dumps(stats) + "\n")
    except _SourceFailed as exc:
        return fail(str(exc))
    except BrokenPipeError:
        raise  # the reader left (`| head`): not an error, main() ends quietly
    except OSError as exc:
        return fail(f"cannot write {args.output or 'to stdout'}: {exc.strerror or exc}")
    if args.format == "csv" and stats["errors"]:
        # CSV has no stats line: the damage is said where the user looks, once, on stderr
        damage = (f" ({stats['damaged_records']} damaged records, {stats['damaged_bytes']} damaged bytes skipped)"
                  if stats.get("damaged_records") else "")
        print(f"studio decode: {args.source}: {stats['errors']} errors{damage}", file=sys.stderr)
    return 0
