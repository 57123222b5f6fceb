"""`studio fuse`'s work: one algorithm over a whole studio CSV or recording, one output row per input row."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from studio.errors import StudioError


@dataclass(frozen=True, slots=True)
class FuseOptions:
    """What to fuse and how."""

    input: str
    """Studio CSV, recording or raw byte file."""
    algorithm: str
    """Any name `canonical_algorithm` takes (studio, NXP or reference algorithm)."""
    frame: str = "NED"
    """Output frame: NED, Android or Win8 (default NED)."""
    mag_status: bool = False
    """Add the magnetometer's status columns (`table.MAG_STATUS_COLUMNS`) to the table (default off)."""


@dataclass(frozen=True, slots=True)
class FusedTable:
    """The output table and what the estimator refused on the way."""

    header: tuple[str, ...]
    table: np.ndarray
    """(N, k) floats, NaN = empty cell; one row per input row."""
    skipped: int
    """Non-finite readings the estimator dropped (0 for a clean input)."""
    dropped: dict[str, int]
    """Those per reading (time, accel, gyro, mag, pressure)."""
    texts: Mapping[int, np.ndarray] = field(default_factory=dict)
    """The text cells by column (the magnetometer's reason), for `number_csv.write_table`."""


def fuse_input(options: FuseOptions) -> FusedTable:
    """Loads `options.input`, runs the algorithm over it and returns its table; `StudioError` when the
    algorithm, the frame or the input is unusable (an input without what the algorithm reads included)."""
    from studio.export.session import SENSORS_NEEDED
    from studio.fusion import canonical_algorithm, canonical_frame, make_estimator
    from studio.fusion.table import fusion_arrays, result_table, result_texts
    from studio.sources import READING_WORDS, SourceError, load_sample_arrays, readings_problem, word_list

    try:
        algorithm = canonical_algorithm(options.algorithm)
        frame = canonical_frame(options.frame)
    except ValueError as e:
        raise StudioError(e) from e
    try:
        arrays = load_sample_arrays(options.input)
    except (SourceError, OSError, ValueError) as e:
        raise StudioError(f"cannot read {options.input}: {e}") from e
    except Exception as e:  # a decoder failure must still give one line, not a traceback
        raise StudioError(f"cannot read {options.input}: {type(e).__name__}: {e}") from e
    if not len(arrays):
        raise StudioError(f"{options.input}: no samples")
    # every row would come out empty: an input without what the algorithm reads is unusable, not a result
    needed = SENSORS_NEEDED[algorithm]
    problem = readings_problem(options.input, arrays, needed)
    if problem:
        raise StudioError(f"{problem}; {algorithm} reads the {word_list([READING_WORDS[n] for n in needed], 'and')}")
    if arrays.present["t_s"].any():  # times that are all text drop every row; no time at all is the nominal clock
        problem = readings_problem(options.input, arrays, ("t_s",))
        if problem:
            raise StudioError(problem)
    est = make_estimator(algorithm, frame)
    t_in, t, acc, gyr, mag, pres, temp = fusion_arrays(arrays)
    res = est.update_batch(t, acc, gyr, mag, pres, temp)
    header, table = result_table(t_in, res, est, mag_status=options.mag_status)
    return FusedTable(header, table, est.skipped, est.dropped, result_texts(res, header))
