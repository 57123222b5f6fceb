"""Reading sample streams from files: the studio CSV sample format, and (through the device layer) recordings.

`load_samples(path)` is what the offline commands (magcal, accelcal, fuse, noise) call.
The CSV format is DESIGN.md's: a header naming columns, any subset in any order, empty or `nan`
cells meaning "no reading".
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Iterable, Iterator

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


def _cell(row: dict[str, str], name: str) -> float | None:
    text = (row.get(name) or "").strip()
    if not text or text.lower() == "nan":
        return None
    try:
        return float(text)
    except ValueError:
        return math.nan  # counted as a bad reading by consumers, never silently dropped


def _vector(row: dict[str, str], names: tuple[str, str, str]) -> tuple[float, float, float] | None:
    values = [_cell(row, n) for n in names]
    if any(v is None for v in values):
        return None
    return (values[0], values[1], values[2])  # type: ignore[return-value]


def iter_csv_samples(lines: Iterable[str]) -> Iterator[Sample]:
    """Samples from studio-CSV text lines; raises SourceError when no known column is present."""
    reader = csv.DictReader(lines)
    header = [h.strip() for h in (reader.fieldnames or [])]
    if not set(header) & set(SAMPLE_COLUMNS):
        raise SourceError(
            f"no studio CSV columns in header {header[:6]}; expected some of {', '.join(SAMPLE_COLUMNS)}"
        )
    reader.fieldnames = header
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
