"""An output file of an offline command, removed again when writing fails, so no half-written file is left."""

from __future__ import annotations

from pathlib import Path


class OutputFile:
    """`with OutputFile(path) as f:` opens OUT for UTF-8 text (or bytes with `binary=True`); an exception
    inside the block closes and deletes the file before it propagates.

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
        self._f.close()
        if exc_type is not None and self.path.is_file() and not self.path.is_symlink():
            self.path.unlink(missing_ok=True)
