"""Where a session's file came from: device, board, firmware, host, date, duration, notes and markers.

`read_provenance(path)` reads it from what the file holds and never raises:

- a studio recording: its header record (device URL, dialect, studio version, `host` and `started_utc`
  from the writer, the user's notes, the calibration in use), its mark records (the user's markers,
  gaps, link events, each at its host time from the start), its last record's host time (how long it
  was recorded) and whether it was closed cleanly; the board's name, id and firmware from the first
  `BoardInfo` the stream decodes to (the header's `board`, written by the page's recorder, when the
  stream has none);
- a studio CSV: only its name; everything else is unknown, and `unknown_reason` says why;
- a raw byte file: the board's own `BoardInfo`, if any.

A field that a recording could have carried but does not (made before the studio wrote it) is None, and
`NOT_RECORDED` is how the report words it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

NOT_RECORDED = "not recorded"
"""What the report says for a field an older recording does not carry."""


@dataclass(frozen=True, slots=True)
class Marker:
    """One mark record: a user's marker, a gap, or a link event."""

    at_s: float
    """Host time from the start of the recording, s."""
    kind: str
    """"marker", "gap", "link" or "other"."""
    text: str
    """What it says, as plain text (never markup)."""


@dataclass(frozen=True, slots=True)
class Provenance:
    """What a session's file says about where it came from (None: the file does not say)."""

    file_name: str
    source: str
    """"recording", "csv", "raw" (a plain byte file) or "unreadable"."""
    device: str | None = None
    """The device URL it was recorded from."""
    dialect: str | None = None
    board_name: str | None = None
    board_id: int | None = None
    board_id_is_unique: bool | None = None
    """False when the id names only the model (NXP's board byte), None when not known."""
    shield_id: int | None = None
    firmware: str | None = None
    firmware_build: int | None = None
    host: str | None = None
    """The name of the computer that recorded it."""
    started_utc: str | None = None
    """Wall-clock start, ISO 8601 UTC."""
    recorded_s: float | None = None
    """Host time from the header to the last record, s (a recording only)."""
    studio_version: str | None = None
    notes: str = ""
    """The user's notes from the header, plain text."""
    markers: tuple[Marker, ...] = ()
    calibration: Mapping[str, Any] | None = None
    """The header's `calibration` object (`{"magnetic": ..., "accel": ..., "gyro": ...}`), None without."""
    clean_end: bool | None = None
    """True when the recording was closed properly; None for other files."""
    damaged_records: int = 0
    unknown_reason: str | None = None
    """Why most fields are unknown (a CSV carries no metadata, the file could not be read...)."""
    problems: tuple[str, ...] = field(default_factory=tuple)
    """What could not be read, in plain words."""

    def to_json(self) -> dict[str, Any]:
        out = {name: getattr(self, name) for name in self.__dataclass_fields__}
        out["markers"] = [{"at_s": m.at_s, "kind": m.kind, "text": m.text} for m in self.markers]
        out["problems"] = list(self.problems)
        return out


def _text(value: Any) -> str | None:
    """A header value as plain text, None when absent or empty."""
    if value is None:
        return None
    text = value if isinstance(value, str) else json.dumps(value, default=str)
    return text.strip() or None


def _int(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def marker_of(at_s: float, info: Any) -> Marker:
    """A mark record's JSON as a `Marker` (the recorder writes {"marker": text}, {"gap": why} and
    {"link": {"state": ..., "reason": ...}})."""
    at = float(at_s) if isinstance(at_s, (int, float)) and math.isfinite(at_s) else math.nan
    if not isinstance(info, Mapping):
        return Marker(at, "other", _text(info) or "")
    if "marker" in info:
        return Marker(at, "marker", _text(info["marker"]) or "")
    if "gap" in info:
        return Marker(at, "gap", _text(info["gap"]) or "gap")
    if isinstance(info.get("link"), Mapping):
        link = info["link"]
        state = _text(link.get("state")) or "changed"
        reason = _text(link.get("reason"))
        return Marker(at, "link", f"link {state}" + (f": {reason}" if reason else ""))
    return Marker(at, "other", _text(dict(info)) or "")


def _board_fields(board: Any) -> dict[str, Any]:
    """The Provenance fields of a `BoardInfo`, or of its JSON in a header (the page's recorder writes it)."""
    get = (lambda k: board.get(k)) if isinstance(board, Mapping) else (lambda k: getattr(board, k, None))
    unique = get("board_id_is_unique")
    return {"dialect": _text(get("dialect")), "board_name": _text(get("name")), "board_id": _int(get("board_id")),
            "board_id_is_unique": unique if isinstance(unique, bool) else None,
            "shield_id": _int(get("shield_id")), "firmware": _text(get("firmware")),
            "firmware_build": _int(get("firmware_build"))}


def first_board_info(items: Iterable[Any]) -> Any | None:
    """The first decoded `BoardInfo` that names the firmware, else the last one (None: there is none).

    Stops as soon as the firmware is named, so a long recording is not decoded to its end twice."""
    from studio.samples import BoardInfo

    last = None
    for item in items:
        if isinstance(item, BoardInfo):
            last = item
            if item.firmware or item.firmware_build is not None:
                break
    return last


def _decoded_board(path: Path, dialect: str | None) -> tuple[Any | None, str | None]:
    """(the stream's BoardInfo or None, a problem or None)."""
    from studio.device import decode_bytes_stream
    from studio.recording import iter_file_chunks

    try:
        return first_board_info(decode_bytes_stream(iter_file_chunks(path), dialect)), None
    except Exception as exc:  # an undecodable stream costs the board fields, never the report
        return None, f"the board's own description could not be decoded ({type(exc).__name__}: {exc})"


def _recording(path: Path) -> Provenance:
    from studio.recording import HEADER, MARK, iter_records
    from studio.transports.replay import board_mark

    header: dict[str, Any] = {}
    markers: list[Marker] = []
    problems: list[str] = []
    last_t = None
    report: list = []
    for record in iter_records(path, report):
        last_t = record.host_t_s
        if record.kind not in (HEADER, MARK):
            continue
        try:
            info = record.json()
        except ValueError:
            problems.append(f"a {'header' if record.kind == HEADER else 'mark'} record at byte {record.offset} "
                            "is not JSON")
            continue
        if record.kind == HEADER and not header and isinstance(info, dict):
            header = info
        elif record.kind == MARK and not board_mark(record):  # the board's key names it, it marks nothing
            markers.append(marker_of(record.host_t_s, info))
    read = report[0] if report else None
    if not header:
        problems.append("the recording has no readable header: device, host, date and notes are unknown")
    dialect = _text(header.get("dialect"))
    board, problem = _decoded_board(path, dialect)
    problems += [problem] if problem else []
    fields = _board_fields(board if board is not None else header.get("board") or {})
    fields["dialect"] = dialect or fields["dialect"]
    calibration = header.get("calibration")
    recorded = float(last_t) if last_t is not None and math.isfinite(last_t) and last_t >= 0 else None
    return Provenance(
        file_name=path.name, source="recording", device=_text(header.get("device")), host=_text(header.get("host")),
        started_utc=_text(header.get("started_utc")), recorded_s=recorded,
        studio_version=_text(header.get("studio_version")), notes=_text(header.get("notes")) or "",
        markers=tuple(markers), calibration=calibration if isinstance(calibration, Mapping) else None,
        clean_end=None if read is None else read.clean_end,
        damaged_records=0 if read is None else read.damaged_records, problems=tuple(problems), **fields)


def read_provenance(path: str | Path) -> Provenance:
    """What the file at `path` says about where it came from; never raises (see the module text)."""
    from studio.recording import is_recording
    from studio.sources import looks_like_csv

    path = Path(path)
    try:
        if looks_like_csv(path):
            return Provenance(path.name, "csv", unknown_reason=(
                "a studio CSV carries no metadata: device, board, firmware, host, date, notes and markers "
                "are unknown"))
        if is_recording(path):
            return _recording(path)
    except (OSError, ValueError) as exc:
        return Provenance(path.name, "unreadable", unknown_reason=f"the file could not be read ({exc})")
    board, problem = _decoded_board(path, None)
    return Provenance(path.name, "raw", **_board_fields(board or {}),
                      unknown_reason="a raw byte file carries no header: device, host, date and notes are unknown",
                      problems=(problem,) if problem else ())
