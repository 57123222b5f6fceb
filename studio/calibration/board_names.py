"""Board keys as calibration file names: one key, one name, and back; no name leaves the store folder.

A key is kept as it is where it is made of ASCII letters, digits, `-`, `_` and `.` (every key the studio
makes itself: `studio.samples.BoardInfo.key`), so those files keep their names. Any other character, `%`
itself and a leading `.` (so `.`, `..` and hidden names cannot occur) are written as `%XX`, one per UTF-8
byte; the empty key is `%`. Decoding undoes exactly that, so two keys never share a file and a name read
back from the folder gives its key. A key differing only in letter case from another gets a name
differing only in case: on a case-insensitive file system (macOS, Windows) those two share a file.

Files of earlier studios were named by `legacy_name` (anything else turned into `_`, dots stripped at the
ends), which gave `a/b` and `a_b` one file; `studio.calibration.store` still reads such a file for the key
it names inside.
"""

from __future__ import annotations

import string

KEPT = frozenset(string.ascii_letters + string.digits + "-_.")
"""Characters a file name keeps as they are (a `.` only after the first character)."""
EMPTY_NAME = "%"


def file_stem(board_key: str) -> str:
    """The file name (without `.json`) of `board_key`: injective, reversible by `board_key_of`."""
    key = str(board_key)
    if not key:
        return EMPTY_NAME
    out = []
    for i, c in enumerate(key):
        if c in KEPT and not (i == 0 and c == "."):
            out.append(c)
        else:
            out.extend(f"%{b:02X}" for b in c.encode("utf-8", "surrogatepass"))
    return "".join(out)


def board_key_of(stem: str) -> str | None:
    """The key whose `file_stem` is `stem`, or None when no key's is (a file named by hand or by `legacy_name`)."""
    if stem == EMPTY_NAME:
        return ""
    raw = bytearray()
    i = 0
    while i < len(stem):
        c = stem[i]
        if c == "%":
            pair = stem[i + 1:i + 3]
            if len(pair) != 2 or any(h not in "0123456789ABCDEF" for h in pair):
                return None
            raw.append(int(pair, 16))
            i += 3
        elif c in KEPT:
            raw.extend(c.encode("ascii"))
            i += 1
        else:
            return None
    try:
        key = raw.decode("utf-8", "surrogatepass")
    except UnicodeDecodeError:
        return None
    return key if file_stem(key) == stem else None  # only the one spelling `file_stem` gives is a key's


def legacy_name(board_key: str) -> str:
    """The file name (without `.json`) earlier studios gave `board_key` (not one-to-one)."""
    key = "".join(c if c.isalnum() or c in "-_." else "_" for c in str(board_key)).strip(".")
    return key or "board"
