"""`studio decode SOURCE`: decode a recording, a raw byte file or a live device into JSONL or CSV.

Opening and decoding the source is `studio.decoding`'s; this writes its items and the closing stats line.
"""

from __future__ import annotations

import argparse
import json
import sys
from contextlib import contextmanager

from studio.commands._values import count, positive_number
from studio.errors import StudioError

NAME = "decode"
HELP = "Decode a recording, a raw byte file or a device URL into JSON lines (or studio CSV samples)."
OUTPUTS = ("output",)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", help="recording (.sfr), raw byte file, HID report hex file, or device URL")
    p.add_argument("--dialect", default="auto", choices=("auto", "native", "nxp", "motioncal", "hid"),
                   help="wire protocol (default: auto-detect; hid needs --hid-descriptor)")
    p.add_argument("--format", default="jsonl", choices=("jsonl", "csv"), help="output format (default jsonl)")
    p.add_argument("--limit", type=count, default=None, help="stop after N decoded messages")
    p.add_argument("--duration", type=positive_number, default=10.0,
                   help="seconds to read from a live device (default 10)")
    p.add_argument("--hid-descriptor", metavar="DESC",
                   help="HID report descriptor file (binary or hex): SOURCE is then hex text, one input report per "
                        "line (report ID first when the descriptor uses IDs). Recordings of hid:// carry their own.")
    p.add_argument("-o", "--output", help="write here instead of stdout ('-' = stdout)")


@contextmanager
def _output(path: str | None):
    """The text stream to write to: stdout for no -o (or "-"), else an `OutputFile` (gone again on failure)."""
    from studio.output_files import STDOUT, OutputFile

    if path is None or path == STDOUT:
        yield sys.stdout
        return
    with OutputFile(path) as f:
        yield f


def run(args: argparse.Namespace) -> int:
    from firmware_protocol.errors import DecodeError
    from studio.decoding import DecodeOptions, open_source, stats_line
    from studio.samples import Sample
    from studio.sources import write_csv_samples

    opened = open_source(DecodeOptions(args.source, args.dialect, args.hid_descriptor, args.duration))
    items, decoder, report = opened.items, opened.decoder, opened.report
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
    except BrokenPipeError:
        raise  # the reader left (`| head`): not an error, main() ends quietly
    except OSError as exc:
        raise StudioError(f"cannot write {args.output or 'to stdout'}: {exc.strerror or exc}") from exc
    if args.format == "csv" and stats["errors"]:
        # CSV has no stats line: the damage is said where the user looks, once, on stderr
        damage = (f" ({stats['damaged_records']} damaged records, {stats['damaged_bytes']} damaged bytes skipped)"
                  if stats.get("damaged_records") else "")
        print(f"studio decode: {args.source}: {stats['errors']} errors{damage}", file=sys.stderr)
    return 0
