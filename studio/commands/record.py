"""`studio record DEVICE -o FILE`: record a board's raw stream (no UI), surviving unplug and replug."""

from __future__ import annotations

import argparse
import signal
import sys
import time

from studio.commands._values import positive_number
from studio.errors import StudioError

NAME = "record"
HELP = "Record the raw byte stream of a device to a studio recording (replays exactly; crash-safe)."
OUTPUTS = ("output",)
REPLACES_RECORDINGS = True
"""`record --force` may put a new session in place of an existing recording; every other command never may."""
CLOSE_WAIT_S = 60.0
"""How long `record` waits, after stopping, for the recording to be closed on the disk, s."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("device", help="device URL (see `studio ports`)")
    p.add_argument("-o", "--output", required=True, help="recording file to write (.sfr)")
    p.add_argument("--duration", type=positive_number, default=None, help="seconds to record (default: until Ctrl-C)")
    p.add_argument("--dialect", default="auto", choices=("auto", "native", "nxp", "motioncal", "hid"))
    p.add_argument("--note", default="", help="a note stored in the recording header")


def recording_header(url: str, dialect: str | None, note: str = "") -> dict:
    import platform

    import studio

    return {"device": url, "dialect": dialect, "studio_version": studio.__version__,
            "python": platform.python_version(), "notes": note}


def run(args: argparse.Namespace) -> int:
    from studio.pipeline import Pipeline, RecordingListener
    from studio.transports import scheme_of
    from studio.transports.base import TransportError

    try:
        scheme_of(args.device)
    except TransportError as exc:
        raise StudioError(str(exc))
    dialect = None if args.dialect == "auto" else args.dialect
    try:
        recorder = RecordingListener(args.output, recording_header(args.device, dialect, args.note))
    except OSError as exc:
        raise StudioError(f"cannot write {args.output}: {exc}")
    pipeline = Pipeline()
    pipeline.subscribe(recorder)
    stop = {"now": False}

    def _stop(_signum, _frame) -> None:
        stop["now"] = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    pipeline.start(args.device, dialect)
    start = time.monotonic()
    last_status = ""
    named_key = None
    try:
        while (not stop["now"] and recorder.error is None
               and (args.duration is None or time.monotonic() - start < args.duration)):
            time.sleep(0.1)
            snap = pipeline.snapshot()
            key = snap.calibration.board_key
            if key is not None and key != named_key:  # known after the board's first messages: a mark
                recorder.name_board(key, snap.calibration.board_key_source)
                named_key = key
            status = snap.status
            if status != last_status:
                print(status, file=sys.stderr, flush=True)
                last_status = status
    finally:
        pipeline.stop()
        # A loaded disk may still be writing after the pipeline's own wait: the count below is of the
        # closed file, so wait for it (the writer only drains its queue and closes, it never blocks for long).
        recorder.join(time.monotonic() + CLOSE_WAIT_S)
    if recorder.error is not None:
        # The recording stopped itself (a full disk, a failing write); what was flushed before is kept.
        from studio.wording import reason, size_text

        raise StudioError(f"recording stopped: {reason(recorder.error)}; {size_text(recorder.writer.bytes_recorded)} "
                          f"recorded so far are kept in {args.output}", exit_code=1)
    print(f"recorded {recorder.writer.bytes_recorded} bytes ({written_samples(args.output, dialect)} samples) "
          f"to {args.output}", file=sys.stderr)
    return 0


def written_samples(path, dialect: str | None) -> int:
    """The samples the closed recording decodes to (what `studio decode` will find in it).

    Counted from the file rather than from the live decoder: under load the live view may shed samples
    or stop before the writer has drained its queue, and the two counts then disagree."""
    from studio.device import decode_file
    from studio.samples import Sample

    return sum(isinstance(item, Sample) for item in decode_file(path, dialect))
