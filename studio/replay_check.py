"""Whether a file can be replayed: a studio recording whose data decodes to at least one reading, else why not.

`studio replay` asks before it serves anything, so a folder, an empty or garbage file, a header-only
recording or one whose readings are all NaN is one line (exit 2) instead of a page that never moves.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

from studio.samples import Sample, is_finite_vec


def replay_problem(path: str | Path, dialect: str | None = None) -> str | None:
    """Why `path` cannot be replayed, in one line naming it, or None when it can.

    The data is decoded (as the replay would, with the recording's dialect unless `dialect` is given) up
    to its first sample with a finite accelerometer, gyroscope or magnetometer reading, so a good recording
    costs one read of the file and a few messages of decoding.
    """
    from studio.device import decoder_for
    from studio.recording import DATA, HEADER, is_recording, iter_records

    p = Path(path)
    if p.is_dir():
        return f"{path} is a folder: give a recording file (.sfr)"
    try:
        if not p.exists():
            return f"{path}: no such recording"
        if p.stat().st_size == 0:
            return f"{path} is empty: nothing to replay"
        if not is_recording(p):
            return f"{path} is not a studio recording (.sfr, made by `studio record` or the page)"
        records = list(iter_records(p))
    except (OSError, ValueError) as exc:
        return f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}"
    header = next((r for r in records if r.kind == HEADER), None)
    data = [r for r in records if r.kind == DATA]
    if not data:
        return f"{path} holds no recorded data (a header only): nothing to replay"
    if dialect in (None, "auto") and header is not None:
        try:
            named = header.json().get("dialect")
        except (ValueError, AttributeError):
            named = None
        dialect = named if isinstance(named, str) and named else None
    samples = 0
    for item in _decoded(decoder_for(dialect), data):
        if isinstance(item, Sample):
            samples += 1
            if any(is_finite_vec(v) for v in (item.accel_g, item.gyro_dps, item.mag_ut)):
                return None
    if not samples:
        return f"{path}: its data decodes to no samples (not a board's stream?): nothing to replay"
    return f"{path}: none of its {samples} samples has a finite reading (all NaN or infinite): nothing to replay"


def _decoded(decoder, data) -> Iterator:
    """The decoder's items for the data records, in order, and what it holds back at the end."""
    for record in data:
        yield from decoder.feed(record.payload, record.host_t_s)
    if hasattr(decoder, "flush"):
        yield from decoder.flush()
