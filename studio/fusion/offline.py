"""`studio fuse`'s work: one algorithm over a whole studio CSV or recording, one output row per input row."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from studio.errors import StudioError


@dataclass(frozen=True, slots=True)
class FuseOptions:
    """What to fuse and how."""

    input: str
    """Studio CSV, recording or raw byte file."""
    algorithm: str
    """A studio or reference algorithm `canonical_algorithm` takes, or an NXP name (Q3 … Q9, V7 names)."""
    frame: str = "NED"
    """Output frame: NED, Android or Win8 (default NED)."""
    mag_status: bool = False
    """Add the magnetometer's status columns (`table.MAG_STATUS_COLUMNS`) to the table (default off)."""
    calibration: str | None = None
    """Magnetic calibration file (`studio magcal --json` result or a board's file): NXP's stored calibration
    for NXP's algorithms, applied to the magnetometer first for the others; None: NXP's live calibration."""
    oversample: int | None = None
    """NXP's algorithms: samples per fusion step (None: round(rate / 40))."""
    magcal_events: bool = False
    """NXP's algorithms without a calibration: also return the live calibration's solver completions."""
    mag_calibration: str | None = None
    """"live": the studio's own live magnetic calibration (the page's, with its ready rules:
    `studio.calibration.live_pass`) on the raw magnetometer in the same pass; None: none (the readings
    as they are, or `calibration`)."""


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
    magcal_header: tuple[str, ...] = ()
    magcal_table: np.ndarray | None = None
    """NXP's live calibration's solver completions (with `magcal_events`), one row each."""
    notes: tuple[str, ...] = ()
    """Lines for the standard error (the live magnetic calibration's outcome)."""
    live_calibration: Any = None
    """With `mag_calibration` "live": its `studio.calibration.live_pass.LivePass` (None otherwise)."""


def fuse_input(options: FuseOptions) -> FusedTable:
    """Loads `options.input`, runs the algorithm over it and returns its table; `StudioError` when the
    algorithm, the frame or the input is unusable (an input without what the algorithm reads included)."""
    from studio.calibration.formats import load_calibration_file
    from studio.export.session import SENSORS_NEEDED
    from studio.fusion import canonical_algorithm, canonical_frame, make_estimator
    from studio.fusion.nxp_v7 import nxp_code
    from studio.fusion.table import fusion_arrays, result_table, result_texts
    from studio.sources import READING_WORDS, SourceError, load_sample_arrays, readings_problem, word_list

    nxp = nxp_code(options.algorithm)
    try:
        algorithm = nxp or canonical_algorithm(options.algorithm)
        frame = canonical_frame(options.frame)
        calibration = load_calibration_file(options.calibration).calibration if options.calibration else None
    except ValueError as e:
        raise StudioError(e) from e
    _check_nxp_options(options, nxp, calibration)
    try:
        arrays = load_sample_arrays(options.input)
    except (SourceError, OSError, ValueError) as e:
        raise StudioError(f"cannot read {options.input}: {e}") from e
    except Exception as e:  # a decoder failure must still give one line, not a traceback
        raise StudioError(f"cannot read {options.input}: {type(e).__name__}: {e}") from e
    if not len(arrays):
        raise StudioError(f"{options.input}: no samples")
    # every row would come out empty: an input without what the algorithm reads is unusable, not a result
    needed = _nxp_sensors(nxp) if nxp else SENSORS_NEEDED[algorithm]
    problem = readings_problem(options.input, arrays, needed)
    if problem:
        raise StudioError(f"{problem}; {algorithm} reads the {word_list([READING_WORDS[n] for n in needed], 'and')}")
    if arrays.present["t_s"].any():  # times that are all text drop every row; no time at all is the nominal clock
        problem = readings_problem(options.input, arrays, ("t_s",))
        if problem:
            raise StudioError(problem)
    t_in, t, acc, gyr, mag, pres, temp = fusion_arrays(arrays)
    if nxp:
        from studio.fusion.nxp_v7.table import nxp_fuse_table

        header, table, ev_header, events = nxp_fuse_table(nxp, t_in, acc, gyr, mag, frame, calibration,
                                                          options.oversample)
        if not options.magcal_events:
            ev_header, events = (), None
        return FusedTable(header, table, 0, {}, magcal_header=ev_header, magcal_table=events)
    if calibration is not None:
        mag = calibration.apply_array(mag)
    relock, notes, live = None, (), None
    if options.mag_calibration is not None:
        from studio.calibration.live_pass import live_calibration_pass

        live = live_calibration_pass(t, acc, mag, gyro_dps=gyr)
        mag, relock, notes = live.mag_ut, live.relock_rows, (live.summary(),)
    est = make_estimator(algorithm, frame)
    res = est.update_batch(t, acc, gyr, mag, pres, temp, relock_rows=relock)
    header, table = result_table(t_in, res, est, mag_status=options.mag_status)
    return FusedTable(header, table, est.skipped, est.dropped, result_texts(res, header), notes=notes,
                      live_calibration=live)


def _check_nxp_options(options: FuseOptions, nxp: str | None, calibration) -> None:
    """`StudioError` for options that only NXP's algorithms, or only their live calibration, have, and for
    a live magnetic calibration beside another one."""
    if not nxp and (options.oversample is not None or options.magcal_events):
        raise StudioError("--oversample and --magcal-out are for NXP's algorithms (Q3 ... Q9)")
    if options.oversample is not None and options.oversample < 1:
        raise StudioError(f"--oversample must be at least 1, not {options.oversample}")
    if options.magcal_events and calibration is not None:
        raise StudioError("--magcal-out needs NXP's live calibration: leave out --calibration")
    if options.mag_calibration is not None:
        if options.mag_calibration != "live":
            raise StudioError(f"--mag-calibration takes 'live', not {options.mag_calibration!r}")
        if nxp:
            raise StudioError("--mag-calibration live is for the studio's and the reference algorithms: NXP's "
                              "algorithms run NXP's own live calibration when --calibration is left out")
        if calibration is not None:
            raise StudioError("--mag-calibration live calibrates the raw magnetometer: leave out --calibration")


def _nxp_sensors(code: str) -> tuple[str, ...]:
    from studio.fusion.nxp_v7.table import SENSORS_READ

    return SENSORS_READ[code]
