"""The recordings in the recordings folder that the page may list and open, by plain file name only.

Nothing the page sends reaches the filesystem unchecked: a name must be a plain file name (letters,
digits, '.', '_', '-'; no folders, no '..'), end in `.sfr`, and be a regular file directly inside the
folder (a symbolic link is refused, as it could point anywhere).
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from pathlib import Path

from studio.recording import END, encode_record

RECORDING_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,79}$")
"""A recording's file name as the page may give it (no folders)."""
SUFFIX = ".sfr"
_CLOSING = len(encode_record(END, 0.0, b"{}"))
"""Bytes of the closing record the studio writes (its host time is the recording's length)."""
_TIME = struct.Struct("<d")


@dataclass(frozen=True, slots=True)
class RecordingEntry:
    """One recording the page may open."""

    name: str
    file_bytes: int
    duration_s: float | None
    """From the closing record (None: the recording was cut short; its length would cost a full read)."""


def check_name(name: str) -> str:
    """`name` when it is a plain recording file name; ValueError (one line) otherwise."""
    if not RECORDING_NAME.match(name) or ".." in name:
        raise ValueError(f"recording name {name!r}: use letters, digits, '.', '_' or '-' (no folders)")
    return name


def recording_in(folder: str | Path, name: str) -> Path:
    """The path of the recording `name` directly inside `folder`; ValueError unless it is one there."""
    check_name(name)
    if not name.endswith(SUFFIX):
        raise ValueError(f"{name!r} is not a recording (a {SUFFIX} file)")
    path = Path(folder) / name
    if path.is_symlink() or not path.is_file() or path.resolve().parent != Path(folder).resolve():
        raise ValueError(f"there is no recording {name!r} in {folder}")
    return path


def closed_duration_s(path: Path, file_bytes: int) -> float | None:
    """The host time of the closing record, when the file ends with the studio's own (one 21-byte read)."""
    if file_bytes < _CLOSING:
        return None
    with open(path, "rb") as f:
        f.seek(file_bytes - _CLOSING)
        tail = f.read(_CLOSING)
    at_s = _TIME.unpack_from(tail, 7)[0]  # after b"SR", the kind and the length
    return at_s if tail == encode_record(END, at_s, b"{}") else None  # the CRC checks the rest


def list_recordings(folder: str | Path) -> tuple[RecordingEntry, ...]:
    """The recordings directly in `folder`, by name (none when the folder does not exist)."""
    folder = Path(folder)
    if not folder.is_dir():
        return ()
    entries = []
    for path in sorted(folder.iterdir()):
        try:
            recording_in(folder, path.name)
            size = path.stat().st_size
            entries.append(RecordingEntry(path.name, size, closed_duration_s(path, size)))
        except (ValueError, OSError):
            continue  # not one the page may open, or gone meanwhile
    return tuple(entries)
