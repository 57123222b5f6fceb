"""`studio export --to csv`: the studio CSV sample columns (calibrated), then raw_ columns, then the fuse columns.

Layout (one row per decoded sample, DESIGN.md's contract):
- `t_s, accel_x_g … mag_z_ut, pressure_pa, temperature_c`: the studio CSV sample format, with the
  recording's calibration applied (equal to the raw values when the recording carries none);
- `raw_accel_x_g … raw_mag_z_ut`: the same nine sensor values as decoded. Pressure and temperature have
  no calibration, so they have no raw_ twin;
- with one `--algorithm`: the `studio fuse` columns after its `t_s` (already the first column):
  `qw, qx, qy, qz, roll_deg, pitch_deg, yaw_deg, compass_deg`, plus `gyro_offset_{x,y,z}_dps` for the
  Kalman filters and the reference algorithms (vqf, fusion and their 6-D forms) and `altitude_m` for
  altitude (its filtered temperature is `altitude_temperature_c`, so as not to clash with the sample
  column);
- with `mag_status`, after an algorithm's columns, for those that judge the field (kalman9, vqf, fusion):
  `mag_disturbed_since_s`, `mag_disturbed_reason` (text) and `mag_disturbed` (studio.fusion.table);
- with several algorithms: the same columns, each prefixed with the algorithm name (`kalman9_qw`, ...);
- last, `marker`: text, empty except on the row nearest in host time to each marker added while
  recording (its text; several on one row are joined by " | "), and on the first row the recording's
  note as "note: TEXT". Appended last so that every column before it keeps its place.

Empty cells mean "no reading" (or no orientation yet), as in the sample format. Numbers are written
shortest round-trip (studio.export.number_csv), so a reader gets back exactly the decoded float.
"""

from __future__ import annotations

from typing import Sequence, TextIO

import numpy as np

from studio.export.number_csv import ROWS_PER_WRITE, rows_text, text_cell, with_texts
from studio.export.progress import SILENT, Progress
from studio.export.session import VECTORS, Session, fuse
from studio.markers import marker_text, recording_note
from studio.sources import SAMPLE_COLUMNS

VECTOR_COLUMNS = SAMPLE_COLUMNS[1:10]
"""accel_x_g … mag_z_ut, in the order of the sample format."""
RAW_COLUMNS = tuple(f"raw_{c}" for c in VECTOR_COLUMNS)
MARKER_COLUMN = "marker"
MARKER_SEPARATOR = " | "
"""Between the texts of markers that land on the same row."""
NOTE_PREFIX = "note: "


def fuse_columns(session: Session, algorithm: str, frame: str, prefix: str,
                 mag_status: bool = False) -> tuple[list[str], np.ndarray, dict[int, np.ndarray]]:
    """(names, (N, k) table, text cells by column) of one algorithm's `studio fuse` columns without t_s,
    names prefixed."""
    from studio.fusion.table import result_table, result_texts

    res, est = fuse(session, algorithm, frame)
    header, table = result_table(session.t_s, res, est, mag_status)
    texts = result_texts(res, header)
    names, cols, out_texts = [], [], {}
    for i, name in enumerate(header):
        if name == "t_s":
            continue
        clash = not prefix and name in SAMPLE_COLUMNS
        if i in texts:
            out_texts[len(names)] = texts[i]
        names.append(f"{prefix}{name}" if not clash else f"{algorithm}_{name}")
        cols.append(table[:, i])
    return names, np.column_stack(cols) if cols else np.zeros((len(session), 0)), out_texts


def csv_table(session: Session, algorithms: Sequence[str] = (), frame: str = "NED",
              progress: Progress = SILENT,
              mag_status: bool = False) -> tuple[list[str], np.ndarray, dict[int, np.ndarray]]:
    """The export's header, its (N, k) float table (NaN = empty cell) and its text cells by column (the
    magnetometer's reasons with `mag_status`)."""
    n = len(session)
    names = list(SAMPLE_COLUMNS) + list(RAW_COLUMNS)
    cols = [session.t_s[:, None]]
    cols += [session.cal[k] for k in VECTORS]
    cols += [session.raw["pressure_pa"][:, None], session.raw["temperature_c"][:, None]]
    cols += [session.raw[k] for k in VECTORS]
    many = len(algorithms) > 1
    texts: dict[int, np.ndarray] = {}
    if algorithms:
        task = progress.task("fusing", len(algorithms))
        for alg in algorithms:
            fnames, ftable, ftexts = fuse_columns(session, alg, frame, f"{alg}_" if many else "", mag_status)
            texts.update({len(names) + i: cells for i, cells in ftexts.items()})
            names += fnames
            cols.append(ftable)
            task.advance(1)
        task.done()
    table = np.hstack(cols) if n else np.zeros((0, len(names)))
    return names, table, texts


def marker_cells(session: Session) -> dict[int, str]:
    """Row → text of the `marker` column: the note on row 0, each user's marker on the row nearest its time.

    A marker's time is its record's host time, the clock the samples of a recording carry too; where
    the samples have no host time, it goes on the row of the next sample after it.
    """
    n = len(session)
    texts: dict[int, list[str]] = {}
    if not n:
        return {}
    note = recording_note(session.header)
    if note:
        texts[0] = [NOTE_PREFIX + note]
    host = session.host_t_s
    timed = np.flatnonzero(np.isfinite(host))
    for logged in session.events:
        text = marker_text(logged.item) if isinstance(logged.item, dict) else None
        if text is None:
            continue
        if logged.host_t_s is not None and len(timed):
            row = int(timed[np.argmin(np.abs(host[timed] - logged.host_t_s))])
        else:
            row = min(logged.sample_index, n - 1)
        texts.setdefault(row, []).append(text)
    return {row: MARKER_SEPARATOR.join(parts) for row, parts in texts.items()}


def export_csv(session: Session, out: TextIO, algorithms: Sequence[str] = (), frame: str = "NED",
               progress: Progress = SILENT, mag_status: bool = False) -> int:
    """Writes the studio CSV export of `session` to the text stream `out`; returns the row count."""
    names, table, texts = csv_table(session, algorithms, frame, progress, mag_status)
    cells = marker_cells(session)
    out.write(",".join([*names, MARKER_COLUMN]) + "\n")
    task = progress.task("writing CSV", len(table))
    for start in range(0, len(table), ROWS_PER_WRITE):
        block = table[start:start + ROWS_PER_WRITE]
        # an empty last column makes every line end in ","; the few marked rows get their text after it
        text = rows_text(np.hstack([block, np.full((len(block), 1), np.nan)])).decode("ascii")
        if texts:
            text = with_texts(text, texts, start)
        marked = [row - start for row in cells if start <= row < start + len(block)]
        if marked:
            lines = text.split("\n")
            for i in marked:
                lines[i] += text_cell(cells[start + i])
            text = "\n".join(lines)
        out.write(text)
        task.advance(len(block))
    task.done()
    return len(table)
