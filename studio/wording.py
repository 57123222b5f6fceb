"""Plain-language wording for people: why an operation failed, and how big a file is.

Used by the pipeline's notices, which the page shows as they are: no tracebacks, no errno numbers.
"""

from __future__ import annotations

import errno

_OS_REASONS: dict[int, str] = {
    errno.ENOSPC: "the disk is full",
    errno.EDQUOT: "the disk quota is used up",
    errno.EROFS: "the disk is read-only",
    errno.EIO: "the disk reported an input/output error",
    errno.ENOTDIR: "{path} is not a folder",
    errno.EISDIR: "{path} is a folder",
    errno.EEXIST: "{path} already exists",
    errno.EACCES: "permission denied for {path}",
    errno.EPERM: "permission denied for {path}",
    errno.ENOENT: "{path} does not exist",
    errno.ENAMETOOLONG: "the file name {path} is too long",
}

EXPECTED = (ValueError,)
"""Exceptions whose message is already a sentence for people (the studio raises them to refuse things)."""


def reason(exc: BaseException, expected: tuple[type[BaseException], ...] = EXPECTED,
           name_class: bool = True) -> str:
    """Why `exc` happened, in plain words; the exception's class follows in brackets (unless `name_class`
    is False) but not for one of `expected` (a refusal whose message already says it all).

    >>> reason(NotADirectoryError(20, "Not a directory", "/x/cal"))
    '/x/cal is not a folder (NotADirectoryError)'
    """
    if isinstance(exc, expected):
        return str(exc) or type(exc).__name__
    if isinstance(exc, OSError) and exc.errno in _OS_REASONS:
        path = exc.filename if exc.filename is not None else "a path"
        text = _OS_REASONS[exc.errno].format(path=path)
    elif isinstance(exc, OSError) and exc.strerror:
        text = exc.strerror[0].lower() + exc.strerror[1:]
        if exc.filename is not None:
            text += f": {exc.filename}"
    else:
        text = str(exc) or "no details"
    return f"{text} ({type(exc).__name__})" if name_class else text


def size_text(n_bytes: int) -> str:
    """A byte count as people read it: '532 bytes', '12.3 kB', '1.2 MB', '3.4 GB' (decimal units, like disks)."""
    if n_bytes < 1000:
        return f"{n_bytes} bytes"
    if n_bytes < 1e6:
        return f"{n_bytes / 1e3:.1f} kB"
    if n_bytes < 1e9:
        return f"{n_bytes / 1e6:.1f} MB"
    return f"{n_bytes / 1e9:.1f} GB"
