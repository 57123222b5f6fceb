"""Output files of the offline commands: checked before any work starts, removed again when writing fails."""

from __future__ import annotations

import os
import stat
from pathlib import Path

STDOUT = "-"
"""The output name that means standard output (where a command offers it) rather than a file."""


def output_problem(path: str | Path | None, force: bool = False, replaces_recordings: bool = False) -> str | None:
    """Why `path` cannot be written, in one line for people, or None when it can (or is None or "-").

    Checked before a command reads its input, so a long decode or fit is never lost to a typo:
    - a folder given as the output, a missing parent folder, a parent that is a file;
    - an existing studio recording: never replaced, `force` or not (it is the raw data everything else is
      made from, and cannot be made again), except by a command that makes recordings
      (`replaces_recordings`: `studio record`) and only with `force`: a new session in its place is what
      the user asked for;
    - any other existing file, unless `force` (the commands' `--force`);
    - an existing file that cannot be opened for writing (it is opened to append, so nothing is changed);
    - a new file that cannot be created: it is created and removed again, since only the attempt tells a
      read-only or virtual file system (or root's bypass of permission bits) from a writable one.
    An existing device, pipe or socket (`/dev/stdout`, `/dev/null`, a FIFO) is asked with `os.access` only:
    opening a FIFO and closing it again would tell its reader the stream has ended.
    """
    if path is None or str(path) == STDOUT:
        return None
    if not str(path):
        return "an empty output file name"
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        st = None
    except OSError as exc:  # e.g. a parent that is a file (ENOTDIR), a loop of symlinks
        return f"cannot write {path}: {exc.strerror or exc}"
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            return f"cannot write {path}: it is a folder; give a file name"
        if not stat.S_ISREG(st.st_mode):
            return None if os.access(p, os.W_OK) else f"cannot write {path}: permission denied"
        if _holds_recording(p) and not replaces_recordings:
            return f"{path} is a studio recording, and the studio never overwrites one: give another output name"
        if not force:
            return f"{path} already exists: give --force to replace it, or another output name"
        return _attempt(path, p, os.O_WRONLY | os.O_APPEND, remove=False)
    parent = p.parent
    try:
        parent_mode = parent.stat().st_mode
    except FileNotFoundError:
        return f"cannot write {path}: no folder {parent}"
    except OSError as exc:
        return f"cannot write {path}: {exc.strerror or exc}"
    if not stat.S_ISDIR(parent_mode):
        return f"cannot write {path}: {parent} is not a folder"
    return _attempt(path, p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, remove=True)


def _holds_recording(p: Path) -> bool:
    """True when the file at `p` is a studio recording (one with a damaged magic included)."""
    from studio.recording import is_recording

    try:
        return is_recording(p)
    except OSError:
        return False  # unreadable: whether it can be written is `_attempt`'s to say


def _attempt(name: str | Path, p: Path, flags: int, remove: bool) -> str | None:
    """Opens `p` with `flags` and closes it again (removing it with `remove`); the failure in one line."""
    try:
        fd = os.open(p, flags, 0o666)
    except FileExistsError:
        return None  # a dangling symlink (writing creates its target), or a file created meanwhile
    except OSError as exc:
        return f"cannot write {name}: {exc.strerror or exc}"
    os.close(fd)
    if remove:
        p.unlink(missing_ok=True)
    return None


class OutputFile:
    """`with OutputFile(path) as f:` opens OUT for UTF-8 text (or bytes with `binary=True`); an exception
    inside the block (or while closing, as a full disk shows at the last flush) deletes the file before
    it propagates.

    Only a regular file is deleted: OUT may be a device or a symlink (`/dev/full`, `/dev/stdout`),
    which must survive a failed write.
    """

    def __init__(self, path: str | Path, binary: bool = False) -> None:
        self.path = Path(path)
        self.binary = binary

    def __enter__(self):
        if self.binary:
            self._f = open(self.path, "wb")
        else:
            self._f = open(self.path, "w", newline="", encoding="utf-8")
        return self._f

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            self._f.close()
        except BaseException:
            self._remove()
            raise
        if exc_type is not None:
            self._remove()

    def _remove(self) -> None:
        if self.path.is_file() and not self.path.is_symlink():
            self.path.unlink(missing_ok=True)


def write_text(path: str | None, text: str) -> str | None:
    """Writes `text` to `path` (None or "-": stdout) through OutputFile; a one-line reason when it fails."""
    import sys

    if path in (None, "-"):
        sys.stdout.write(text)
        sys.stdout.flush()
        return None
    try:
        with OutputFile(path) as f:
            f.write(text)
    except OSError as exc:
        return f"{path}: cannot write it ({exc.strerror or exc})"
    return None
