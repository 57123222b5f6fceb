"""Reading sample streams from files: the studio CSV sample format, and (through the device layer) recordings.

`load_samples(path)` is what the offline commands (magcal, accelcal, noise) call; `load_sample_arrays(path)`
gives the same samples as numpy columns (`SampleArrays`), reading a plain CSV without a Python object
per row (what `studio fuse` calls). The CSV format is DESIGN.md's: a header naming columns, any subset
in any order, empty or `nan` cells meaning "no reading".
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from itertools import product
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from studio.samples import Sample

SAMPLE_COLUMNS = (
    "t_s",
    "accel_x_g", "accel_y_g", "accel_z_g",
    "gyro_x_dps", "gyro_y_dps", "gyro_z_dps",
    "mag_x_ut", "mag_y_ut", "mag_z_ut",
    "pressure_pa", "temperature_c",
)
_VECTORS = {
    "accel_g": ("accel_x_g", "accel_y_g", "accel_z_g"),
    "gyro_dps": ("gyro_x_dps", "gyro_y_dps", "gyro_z_dps"),
    "mag_ut": ("mag_x_ut", "mag_y_ut", "mag_z_ut"),
}


class SourceError(Exception):
    """A file could not be read as samples; the message says why, in one line."""


def _cell_value(text: str) -> float | None:
    """One CSV cell: None for "no reading" (empty or `nan`), NaN when unparseable, else its value."""
    text = text.strip()
    if not text or text.lower() == "nan":
        return None
    try:
        return float(text)
    except ValueError:
        return math.nan  # counted as a bad reading by consumers, never silently dropped


def _cell(row: dict[str, str], name: str) -> float | None:
    return _cell_value(row.get(name) or "")


def _checked_header(fieldnames) -> list[str]:
    """The stripped header names; SourceError when none is a studio column."""
    header = [h.strip() for h in (fieldnames or [])]
    if not set(header) & set(SAMPLE_COLUMNS):
        raise SourceError(
            f"no studio CSV columns in header {header[:6]}; expected some of {', '.join(SAMPLE_COLUMNS)}"
        )
    return header


def _vector(row: dict[str, str], names: tuple[str, str, str]) -> tuple[float, float, float] | None:
    values = [_cell(row, n) for n in names]
    if any(v is None for v in values):
        return None
    return (values[0], values[1], values[2])  # type: ignore[return-value]


def iter_csv_samples(lines: Iterable[str]) -> Iterator[Sample]:
    """Samples from studio-CSV text lines; raises SourceError when no known column is present."""
    reader = csv.DictReader(lines)
    reader.fieldnames = _checked_header(reader.fieldnames)
    for row in reader:
        yield Sample(
            t_s=_cell(row, "t_s"),
            accel_g=_vector(row, _VECTORS["accel_g"]),
            gyro_dps=_vector(row, _VECTORS["gyro_dps"]),
            mag_ut=_vector(row, _VECTORS["mag_ut"]),
            pressure_pa=_cell(row, "pressure_pa"),
            temperature_c=_cell(row, "temperature_c"),
        )


def looks_like_csv(path: Path) -> bool:
    """True when the file starts with a text header line naming a studio column."""
    with open(path, "rb") as f:
        head = f.read(512)
    first = head.split(b"\n", 1)[0]
    try:
        text = first.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return any(name in text for name in SAMPLE_COLUMNS)


def load_samples(path: str | Path) -> list[Sample]:
    """Every sample in a studio CSV or a recording/raw byte file (decoded through the device layer)."""
    path = Path(path)
    if not path.exists():
        raise SourceError(f"{path}: no such file")
    if looks_like_csv(path):
        with open(path, newline="", encoding="utf-8") as f:
            return list(iter_csv_samples(f))
    from studio.device import decode_file  # recordings need the device layer

    return [item for item in decode_file(path) if isinstance(item, Sample)]


FIELDS = ("t_s", "accel_g", "gyro_dps", "mag_ut", "pressure_pa", "temperature_c")
"""`Sample`'s reading fields, in order: the keys of `SampleArrays.present`."""


@dataclass(frozen=True)
class SampleArrays:
    """A sample stream as columns, row i being sample i: what `load_samples` gives, without a Sample per row.

    t_s, pressure_pa, temperature_c are (N,), accel_g, gyro_dps, mag_ut (N, 3), all float, NaN where a
    reading is missing. `present[field]` (N,) bool says which readings exist: a present reading can still
    be NaN (an unparseable cell, which consumers count as bad rather than take for "no reading"), as a
    `Sample` field holding NaN instead of None.
    """

    t_s: np.ndarray
    accel_g: np.ndarray
    gyro_dps: np.ndarray
    mag_ut: np.ndarray
    pressure_pa: np.ndarray
    temperature_c: np.ndarray
    present: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.t_s)

    @classmethod
    def from_samples(cls, samples: Iterable[Sample]) -> SampleArrays:
        """The columns of a sample sequence (a recording's, say)."""
        samples = list(samples)
        n = len(samples)
        cols = {}
        for name in FIELDS:
            vals = [getattr(s, name) for s in samples]
            present = np.fromiter((v is not None for v in vals), bool, n)
            if name in _VECTORS:
                arr = np.full((n, 3), np.nan)
                rows = np.flatnonzero(present)
                if len(rows):
                    arr[rows] = [vals[i] for i in rows.tolist()]
            else:
                arr = np.fromiter((math.nan if v is None else v for v in vals), float, n)
            cols[name] = (arr, present)
        return cls(**{k: v[0] for k, v in cols.items()}, present={k: v[1] for k, v in cols.items()})

    def samples(self) -> list[Sample]:
        """The rows as `Sample`s (None for readings not present)."""
        per_field = []
        for name in FIELDS:
            arr, present = getattr(self, name), self.present[name].tolist()
            if name in _VECTORS:
                vals = [tuple(r) for r in arr.tolist()]
            else:
                vals = arr.tolist()
            per_field.append([v if p else None for v, p in zip(vals, present)])
        return [Sample(t_s=t, accel_g=a, gyro_dps=g, mag_ut=m, pressure_pa=p, temperature_c=c)
                for t, a, g, m, p, c in zip(*per_field)]


def _first_line(data: bytes) -> bytes:
    """The first line without its line end (no copy of the rest, which split() would make)."""
    end = data.find(b"\n")
    return (data if end < 0 else data[:end]).rstrip(b"\r")


def _is_plain(data: bytes) -> bool:
    """True for text the csv module would split on every comma and newline alone: ASCII without quotes
    or NUL, CR only in CRLF line ends, a first line, and no line longer than the csv module's field limit
    (a longer one is left to the csv module, to raise its error)."""
    if not data.isascii() or b'"' in data or b"\0" in data:
        return False
    text = np.frombuffer(data, np.uint8)
    newlines = np.flatnonzero(text == ord("\n"))
    cr_before = np.zeros(len(newlines), bool)
    after_first = newlines > 0
    cr_before[after_first] = text[newlines[after_first] - 1] == ord("\r")
    if np.count_nonzero(text == ord("\r")) != np.count_nonzero(cr_before) or not _first_line(data):
        return False
    lengths = np.diff(np.r_[-1, newlines, len(data)]) - 1  # without the line ends
    lengths[:len(newlines)] -= cr_before
    return int(lengths.max()) <= csv.field_size_limit()


_NULL_CELLS = ["", *("".join(c) for c in product("nN", "aA", "nN"))]
"""The cells pyarrow reads as null, i.e. "no reading": empty, and `nan` in any case (as `_cell_value`)."""


def _arrow_columns(data: bytes) -> tuple[int, dict[str, tuple[np.ndarray, np.ndarray]]] | None:
    """(row count, (values, present) of each known column) of a CSV that `_is_plain`, read by pyarrow's
    C++ CSV parser, or None.

    The fast path for what studio CSVs are: numbers, empty cells and `nan` (both "no reading", as
    `_cell_value` says). pyarrow's number grammar is a subset of Python's float() with the same
    values, so wherever it parses every studio cell the result is the csv module's. Otherwise it
    returns None for the per-row reader: rows of unequal length, unparseable cells, and other NaN
    spellings (`-nan`, ` nan `: a bad reading or "no reading", which `_cell_value` tells apart).
    Why it stays: a 200 000-row studio CSV loads in 0.3 s CPU this way, 6.5 s through `iter_csv_samples`
    (and 1.8 s with the pure-Python column splitter it replaced), next to 5.5 s for all of
    `studio fuse --algorithm kalman9` on it.
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    header = _checked_header(_first_line(data).decode("ascii").split(","))
    index = {name: j for j, name in enumerate(header) if name in SAMPLE_COLUMNS}  # the last repeat wins
    positional = [f"c{j}" for j in range(len(header))]
    keep = [positional[j] for j in index.values()]
    try:
        table = pacsv.read_csv(
            pa.BufferReader(data),
            read_options=pacsv.ReadOptions(column_names=positional, skip_rows=1),
            convert_options=pacsv.ConvertOptions(column_types={c: pa.float64() for c in keep},
                                                 include_columns=keep, null_values=_NULL_CELLS))
    except pa.ArrowInvalid:
        return None
    parsed = {}
    for name, j in index.items():
        col = table.column(positional[j])
        values = np.array(col.to_numpy(zero_copy_only=False), dtype=float)  # null cells become NaN
        nan = np.isnan(values)
        if int(nan.sum()) != col.null_count:
            return None
        parsed[name] = (values, ~nan)
    return table.num_rows, parsed


def load_csv_arrays(path: str | Path) -> SampleArrays:
    """The samples of a studio CSV as columns, equal to `iter_csv_samples` on the same file."""
    path = Path(path)
    with open(path, "rb") as f:
        data = f.read()
    fast = _arrow_columns(data) if _is_plain(data) else None
    if fast is None:
        # anything pyarrow does not read as the csv module would: the one per-row reader
        with open(path, newline="", encoding="utf-8") as f:
            return SampleArrays.from_samples(iter_csv_samples(f))
    n, parsed = fast
    for name in SAMPLE_COLUMNS:
        if name not in parsed:
            parsed[name] = (np.full(n, np.nan), np.zeros(n, bool))
    fields, present = {}, {}
    for name in FIELDS:
        if name in _VECTORS:
            parts = [parsed[c] for c in _VECTORS[name]]
            ok = parts[0][1] & parts[1][1] & parts[2][1]  # a vector is missing when any cell is
            arr = np.column_stack([p[0] for p in parts])
            arr[~ok] = np.nan
        else:
            arr, ok = parsed[name]
        fields[name], present[name] = arr, ok
    return SampleArrays(**fields, present=present)


def load_sample_arrays(path: str | Path) -> SampleArrays:
    """`load_samples(path)` as columns: a studio CSV is read column-wise, a recording decoded as usual."""
    path = Path(path)
    if not path.exists():
        raise SourceError(f"{path}: no such file")
    if looks_like_csv(path):
        return load_csv_arrays(path)
    return SampleArrays.from_samples(load_samples(path))


def write_csv_samples(samples: Iterable[Sample], out, columns: tuple[str, ...] = SAMPLE_COLUMNS) -> int:
    """Writes samples as studio CSV to the text stream `out`; returns the row count."""
    writer = csv.writer(out)
    writer.writerow(columns)
    n = 0
    for s in samples:
        values = {"t_s": s.t_s, "pressure_pa": s.pressure_pa, "temperature_c": s.temperature_c}
        for attr, names in _VECTORS.items():
            vec = getattr(s, attr)
            for i, name in enumerate(names):
                values[name] = None if vec is None else vec[i]
        writer.writerow(["" if values.get(c) is None else repr(float(values[c])) for c in columns])
        n += 1
    return n


READING_WORDS = {"t_s": "time", "accel_g": "accelerometer", "gyro_dps": "gyroscope", "mag_ut": "magnetometer",
                 "pressure_pa": "pressure", "temperature_c": "temperature"}
"""What people call each `SampleArrays` field, for the offline commands' messages."""


def usable_rows(arrays: SampleArrays, name: str) -> np.ndarray:
    """(N,) bool: the rows whose `name` reading is there and a finite number, i.e. one a command can use
    (an empty, `nan`, text or infinite cell is none)."""
    values = getattr(arrays, name)
    finite = np.isfinite(values) if values.ndim == 1 else np.isfinite(values).all(axis=1)
    return arrays.present[name] & finite


def readings_problem(path: str | Path, source: SampleArrays | list[Sample], needed: tuple[str, ...],
                     any_of: bool = False) -> str | None:
    """None when `source` has usable readings of every field in `needed` (of at least one, with `any_of`),
    else the offline commands' one-line exit-2 message naming the file and what is missing.

    Both readers' outputs give the same answer: `source` is `SampleArrays` or the `Sample` list of
    `load_samples`, which mean the same readings.
    """
    arrays = source if isinstance(source, SampleArrays) else SampleArrays.from_samples(source)
    n = len(arrays)
    usable = {name: int(np.count_nonzero(usable_rows(arrays, name))) for name in needed}
    missing = [name for name in needed if not usable[name]]
    if not missing or (any_of and len(missing) < len(needed)):
        return None
    if not any_of:
        missing = missing[:1]
    # a reading that is there but not a number is worth saying: the file has the column, not the values
    bad = int(np.count_nonzero(np.any([arrays.present[name] for name in missing], axis=0))) if n else 0
    detail = f", {bad} with a value that is not a finite number" if bad else ""
    return f"{path}: no {word_list([READING_WORDS[name] for name in missing], 'or')} readings ({n} samples{detail})"


def word_list(words: list[str], conjunction: str) -> str:
    """"a", "a or b", "a, b or c": words joined for a sentence."""
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + f" {conjunction} " + words[-1]


def load_samples_or_reason(path: str | Path) -> tuple[list[Sample], None] | tuple[None, str]:
    """(samples, None), or (None, a one-line reason naming the file): the offline commands' exit-2 message."""
    try:
        return load_samples(path), None
    except Exception as exc:  # any unreadable input is one line for people, never a traceback
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return None, (text if str(path) in text else f"{path}: {text}")
