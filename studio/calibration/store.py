"""Per-board calibration files: one JSON file per board id, one section per calibration kind, with history.

File layout (`<store>/<board_key>.json`, UTF-8; the key written as `studio.calibration.board_names.file_stem`
says, one file per key; files named the older way still read):

    {
      "format": "sensor-fusion-studio calibration",
      "version": 1,
      "board": "<board key>",
      "sections": {
        "magnetic": {"current": {...}, "history": [{...}, ...]},
        "accel":    {"current": {...}, "history": [...]}
      }
    }

Each stored object is the section owner's `to_json()` plus `saved_at` (ISO 8601 UTC, when it was saved)
and `saved_utc` (the same time, under the key older files used). The magnetic one
states its convention ("mag_cal = invW · (mag_raw − V)"), units, model, quality figures, date and point
count; the accelerometer calibration (studio/calibration/accel.py) uses its own section through the same
`load_section`/`save_section` calls.

The history is complete and ordered: `history` holds every earlier saved object, oldest first, and
`current` the newest, so `load_entries` (history + current) is the full list of saves, newest last.
Files written before that kept only the last 20 earlier objects (and only `saved_utc`); they load as they
are, and later saves append to them. Saving an object equal to the current one (the same calibration saved
twice; the save times aside) changes nothing, so the history holds each calibration once.

The store directory is a parameter; the default is $STUDIO_CAL_DIR, else
~/.config/sensor-fusion-studio/calibrations/ (XDG_CONFIG_HOME respected). Writes go to a temporary file
that is renamed over the old one, so a crash never leaves half a file. Unreadable files are reported as
errors (values), not exceptions, by `load_*`.
"""

from __future__ import annotations

import errno
import json
import os
import tempfile
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from studio.calibration.board_names import board_key_of, file_stem, legacy_name
from studio.calibration.magnetic import UNITS, MagCalibration

FORMAT = "sensor-fusion-studio calibration"
VERSION = 1
MAGNETIC = "magnetic"
HISTORY_LIMIT: int | None = None
"""Earlier objects kept per section: None keeps every one (the history is complete; a calibration is about
1 kB, so a thousand saves are 1 MB). An int keeps only that many of the newest."""
SAVED_KEYS = ("saved_at", "saved_utc")
"""The keys the store adds to each object (both hold the save time)."""


def default_store_dir() -> Path:
    """$STUDIO_CAL_DIR, else $XDG_CONFIG_HOME (or ~/.config)/sensor-fusion-studio/calibrations."""
    env = os.environ.get("STUDIO_CAL_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "sensor-fusion-studio" / "calibrations"


def board_file(board_key: str, store_dir: str | Path | None = None) -> Path:
    """The file of board `board_key`: its own name (`board_names.file_stem`: one key, one file), or the file an
    earlier studio wrote for it under its legacy name, while only that one exists and names this board inside."""
    folder = Path(store_dir if store_dir is not None else default_store_dir())
    own = folder / f"{file_stem(board_key)}.json"
    if not _exists(own):
        legacy = folder / f"{legacy_name(board_key)}.json"
        if legacy != own and _owner(legacy) == str(board_key):
            return legacy
    return own


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except OSError:  # a name too long for the file system: no such file, and saving says why
        return False


def _owner(path: Path) -> str | None:
    """The board key a calibration file names inside (None: no such file, unreadable, or it names none)."""
    doc, _ = _read(path)
    board = doc.get("board") if doc is not None else None
    return str(board) if board is not None else None


def _read_board(board_key: str, store_dir: str | Path | None) -> tuple[dict[str, Any] | None, str | None]:
    """`_read` of the board's file; (None, None) when that file belongs to another board (a legacy name that
    two keys shared, e.g. `a_b.json` written for `a/b` is not board `a_b`'s)."""
    doc, err = _read(board_file(board_key, store_dir))
    if doc is not None and doc.get("board") is not None and str(doc["board"]) != str(board_key):
        return None, None
    return doc, err


def _read(path: Path) -> tuple[dict[str, Any] | None, str | None]:
    if not _exists(path):
        return None, None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return None, f"{path}: unreadable calibration file ({exc.__class__.__name__}: {exc})"
    if not isinstance(doc, dict) or not isinstance(doc.get("sections", {}), dict):
        return None, f"{path}: not a calibration file"
    return doc, None


def load_section(board_key: str, section: str, store_dir: str | Path | None = None
                 ) -> tuple[dict[str, Any] | None, str | None]:
    """(the section's current object, error): (None, None) when nothing is stored for it."""
    doc, err = _read_board(board_key, store_dir)
    if doc is None:
        return None, err
    sec = doc.get("sections", {}).get(section)
    if not isinstance(sec, dict) or not isinstance(sec.get("current"), dict):
        return None, None
    return dict(sec["current"]), None


def load_history(board_key: str, section: str, store_dir: str | Path | None = None) -> list[dict[str, Any]]:
    """Earlier objects of a section, oldest first (empty when none or unreadable)."""
    doc, _ = _read_board(board_key, store_dir)
    if doc is None:
        return []
    sec = doc.get("sections", {}).get(section)
    hist = sec.get("history", []) if isinstance(sec, dict) else []
    return [dict(h) for h in hist if isinstance(h, dict)]


def load_entries(board_key: str, section: str, store_dir: str | Path | None = None
                 ) -> tuple[list[dict[str, Any]], str | None]:
    """(every saved object of a section, oldest first and the current one last; error).

    An empty list when nothing is stored; the error is a one-line string for an unreadable file.
    """
    doc, err = _read_board(board_key, store_dir)
    return ([], err) if doc is None else (_entries(doc, section), None)


def load_file_entries(path: str | Path, section: str) -> tuple[list[dict[str, Any]], str | None]:
    """`load_entries` of the board file at `path` (as `stored_boards` lists it)."""
    doc, err = _read(Path(path))
    return ([], err) if doc is None else (_entries(doc, section), None)


def _entries(doc: dict[str, Any], section: str) -> list[dict[str, Any]]:
    """Every saved object of `section` in a calibration file's `doc`, oldest first and the current one last."""
    sec = doc.get("sections", {}).get(section)
    if not isinstance(sec, dict):
        return []
    hist = sec.get("history", [])
    out = [dict(h) for h in hist if isinstance(h, dict)] if isinstance(hist, list) else []
    if isinstance(sec.get("current"), dict):
        out.append(dict(sec["current"]))
    return out


def stored_boards(store_dir: str | Path | None = None) -> list[tuple[str, Path]]:
    """(board key, file) of every board file in the store, sorted by key.

    The key is the file's own `board` (the name it was saved under), else the file name. Files moved aside
    (`*.json.bad`), temporary files and JSON files that are not calibration files are left out; an
    unreadable `*.json` is listed (by its file name), so that `load_file_entries` can say what is wrong with it.
    """
    folder = Path(store_dir if store_dir is not None else default_store_dir())
    try:
        paths = sorted(p for p in folder.glob("*.json") if p.is_file() and not p.name.startswith("."))
    except OSError:
        return []
    found: dict[str, Path] = {}
    for path in paths:
        doc, err = _read(path)
        if doc is None and err is None:
            continue
        if doc is not None and doc.get("format") != FORMAT:
            continue
        named = doc.get("board") if doc is not None else None
        key = str(named) if named is not None else board_key_of(path.stem)
        key = path.stem if key is None else key
        # a key with a legacy file and its own: its own is the one in use (as `board_file` picks)
        if key not in found or path.stem == file_stem(key):
            found[key] = path
    return sorted(found.items(), key=lambda kp: kp[0])


def _same(stored: dict[str, Any], value: dict[str, Any], ignore: tuple[str, ...] = ()) -> bool:
    """True when `value`, as it would be stored, equals the stored object (the save times and `ignore` aside)."""
    try:
        as_stored = json.loads(json.dumps(value))
    except (TypeError, ValueError):
        return False
    skip = set(SAVED_KEYS) | set(ignore)
    strip = lambda d: {k: v for k, v in d.items() if k not in skip}  # noqa: E731
    return strip(stored) == strip(as_stored)


def save_section(board_key: str, section: str, value: dict[str, Any], store_dir: str | Path | None = None,
                 history_limit: int | None = HISTORY_LIMIT, same_ignoring: tuple[str, ...] = ()) -> Path:
    """Stores `value` as the section's current object; the previous one moves to the end of the history.

    Saving a value equal to the current object (save times and the keys `same_ignoring` aside) leaves the
    file as it is. Other sections
    are kept as they are. An unreadable existing file is moved aside to `*.bad` rather than overwritten
    silently. Raises OSError only when the directory cannot be written (NotADirectoryError when the store
    path, or a folder above it, is a file).
    """
    path = board_file(board_key, store_dir)
    if path.parent.exists() and not path.parent.is_dir():
        # mkdir would say "File exists", which reads as if all were well; say what is wrong
        raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(path.parent))
    path.parent.mkdir(parents=True, exist_ok=True)
    path = _claim(board_key, path)
    doc, err = _read(path)
    if err is not None:
        os.replace(path, path.with_suffix(".json.bad"))
        doc = None
    doc = doc or {}
    doc.update({"format": FORMAT, "version": VERSION, "board": str(board_key)})
    sections = doc.setdefault("sections", {})
    sec = sections.get(section) if isinstance(sections.get(section), dict) else {}
    if isinstance(sec.get("current"), dict) and _same(sec["current"], value, same_ignoring):
        return path
    old_history = sec.get("history", [])
    history = [h for h in old_history if isinstance(h, dict)] if isinstance(old_history, list) else []
    if isinstance(sec.get("current"), dict):
        history.append(sec["current"])
    if history_limit is not None:
        history = history[-history_limit:] if history_limit > 0 else []
    entry = dict(value)
    entry["saved_at"] = entry["saved_utc"] = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    sections[section] = {"current": entry, "history": history}
    fd, tmp = tempfile.mkstemp(prefix=".cal-", suffix=".json", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=2, ensure_ascii=False)
            f.write("\n")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _claim(board_key: str, path: Path) -> Path:
    """The board's own file, ready to be written: a legacy file of this board moves to its own name, and a
    legacy file of another board found there moves to that board's own name (or aside, to `*.json.old`,
    when that board already has one), so no save ever writes into another board's file."""
    own = path.parent / f"{file_stem(board_key)}.json"
    if path != own:
        os.replace(path, own)  # this board's legacy file: its history goes on under the board's own name
        return own
    owner = _owner(own)
    if owner is not None and owner != str(board_key):
        theirs = own.parent / f"{file_stem(owner)}.json"
        os.replace(own, theirs if not _exists(theirs) else own.with_suffix(".json.old"))
    return own


SAME_CALIBRATION_IGNORES = ("created_utc",)
"""What two saves of one calibration may differ in: when the fit was made. `studio magcal FILE --save KEY`
run twice fits the same file twice, giving the same numbers at two times; that is one calibration."""


def save_magnetic(board_key: str, cal: MagCalibration, store_dir: str | Path | None = None) -> Path:
    """Saves an accepted magnetic calibration (call on accept); the same numbers as the current one again
    are recorded once (`SAME_CALIBRATION_IGNORES`)."""
    value = cal.to_json()
    value["units"] = dict(UNITS)
    return save_section(board_key, MAGNETIC, value, store_dir, same_ignoring=SAME_CALIBRATION_IGNORES)


def same_magnetic(a: MagCalibration, b: MagCalibration) -> bool:
    """True when saving `b` over `a` records nothing new (the rule `save_magnetic` applies)."""
    return _same(a.to_json(), b.to_json(), SAME_CALIBRATION_IGNORES)


def load_magnetic(board_key: str, store_dir: str | Path | None = None) -> tuple[MagCalibration | None, str | None]:
    """(the stored magnetic calibration, error) for a board (call at connect)."""
    obj, err = load_section(board_key, MAGNETIC, store_dir)
    if obj is None:
        return None, err
    try:
        return MagCalibration.from_json(obj), None
    except ValueError as exc:
        return None, f"{board_file(board_key, store_dir)}: {exc}"


def magnetic_history(board_key: str, store_dir: str | Path | None = None) -> list[MagCalibration]:
    """The magnetic calibrations saved before the current one, oldest first (malformed ones left out).

    `studio.calibration.history.board_calibrations` gives the full list with the save times.
    """
    out = []
    for obj in load_history(board_key, MAGNETIC, store_dir):
        try:
            out.append(MagCalibration.from_json(obj))
        except ValueError:
            continue
    return out
