"""Float tables as CSV rows: shortest round-trip numbers, empty cells for NaN and ±inf, no -0, and text cells put in.

The one writer of number tables, shared by `studio fuse` and `studio export --to csv`. Every cell reads
back with float() as exactly the table's value. pyarrow's C++ formatter writes them (twice as fast as
Python's repr and join, which mattered for `studio fuse`'s throughput), so the spelling is its own:
`1` for 1.0, `0.00001` for 1e-05, `1e+16` for 1e16.
"""

from __future__ import annotations

import csv
import io
from typing import Mapping

import numpy as np

ROWS_PER_WRITE = 65536


def rows_text(table: np.ndarray) -> bytes:
    """The CSV rows of an (N, k) float table, as ASCII bytes with "\n" line ends."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    n, k = table.shape
    if not n or not k:
        return b"\n" * n
    columns = np.ascontiguousarray((table + 0.0).T)  # + 0.0: -0.0 is written as 0
    cells: list = []
    for j, c in enumerate(columns):
        if j and np.array_equal(c, columns[j - 1], equal_nan=True):
            cells.append(cells[-1])  # a repeated column (compass = yaw in NED and Android): formatted once
        else:
            cells.append(_column_text(c))
    sink = pa.BufferOutputStream()
    pacsv.write_csv(pa.Table.from_arrays(cells, names=[f"c{j}" for j in range(k)]), sink,
                    pacsv.WriteOptions(include_header=False, quoting_style="none"))
    return sink.getvalue().to_pybytes()


def _column_text(c: np.ndarray):
    """One column's cells as a pyarrow string array; NaN and ±inf are null (an empty cell)."""
    import pyarrow as pa

    start = np.empty(len(c), bool)
    start[0] = True
    np.not_equal(c[1:], c[:-1], out=start[1:])
    runs = int(np.count_nonzero(start))
    if runs > len(c) // 2:
        return pa.array(c, mask=~np.isfinite(c)).cast(pa.string())
    # runs of one value (a gyro offset held over a fusion period, a slow sensor): format each run once
    v = c[start]
    return pa.array(v, mask=~np.isfinite(v)).cast(pa.string()).take(pa.array(np.cumsum(start) - 1))


def text_cell(text: str) -> str:
    """One CSV cell holding `text`, quoted as the csv module reads it back (commas, quotes, line ends)."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="").writerow([text])
    return buf.getvalue()


def with_texts(lines: str, texts: Mapping[int, np.ndarray], start: int = 0) -> str:
    """Rows from `rows_text` (decoded) with text cells put in: `texts` maps a column to every row's text (an
    object array over the whole table, "" for an empty cell), `start` is the block's first row. The table's
    own cells in those columns must be empty (NaN)."""
    n = lines.count("\n")
    cells: dict[int, dict[int, str]] = {}
    for col, column in texts.items():
        for i in np.flatnonzero(column[start:start + n] != "").tolist():
            cells.setdefault(i, {})[col] = column[start + i]
    if not cells:
        return lines
    rows = lines.split("\n")
    for i, put in cells.items():
        parts = rows[i].split(",")  # numbers hold no commas; every text goes in at once
        for col, text in put.items():
            parts[col] = text_cell(text)
        rows[i] = ",".join(parts)
    return "\n".join(rows)


def write_rows(out, table: np.ndarray, progress_task=None, texts: Mapping[int, np.ndarray] | None = None) -> None:
    """Writes the rows of `table` to `out`, a text or a binary stream, in chunks (advancing `progress_task`);
    `texts`: text cells by column (see `with_texts`)."""
    text_stream = isinstance(out, io.TextIOBase)
    for start in range(0, len(table), ROWS_PER_WRITE):
        block = table[start:start + ROWS_PER_WRITE]
        data = rows_text(block)
        if texts:
            data = with_texts(data.decode("ascii"), texts, start).encode("utf-8")
        out.write(data.decode("utf-8") if text_stream else data)
        if progress_task is not None:
            progress_task.advance(len(block))


def write_table(out, header, table: np.ndarray, texts: Mapping[int, np.ndarray] | None = None) -> None:
    """Writes a header line naming the columns, then the rows of `table` (see `write_rows`)."""
    line = ",".join(header) + "\n"
    out.write(line if isinstance(out, io.TextIOBase) else line.encode("utf-8"))
    if texts:
        write_rows(out, table, texts=texts)
    else:
        write_rows(out, table)
