"""The `studio report` page of one session (its evaluation, where it came from, the calibration it was
recorded with), and `studio noise --plot`'s sheet or page."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from studio.analysis.evaluation import EvaluatedInput, EvaluationOptions, evaluated
from studio.errors import StudioError

PLOT_SUFFIXES = (".png", ".html", ".htm")


def report_page(input_path: str, result: EvaluatedInput, title: str, plots: bool = True) -> str:
    """The page of one evaluated session: where it came from, the calibration it was recorded with, and its
    figures. `studio noise --plot OUT.html` writes the same page.

    Raises `PlotsUnavailable` when plots are asked for and matplotlib is missing.
    """
    import time

    from studio.analysis.calibration_review import review_calibration
    from studio.analysis.provenance import read_provenance
    from studio.analysis.report import render_html

    provenance = read_provenance(input_path)
    # the calibration is checked on the raw readings evaluated, those of the still span
    calibration = review_calibration(provenance.calibration if provenance.source == "recording" else None,
                                     result.arrays.mag_ut, result.arrays.accel_g)
    still = result.still
    record_s = None
    if still is not None and still.record_start_s is not None and still.record_end_s is not None:
        record_s = (still.record_start_s, still.record_end_s)
    return render_html(result.ev, result.arrays, title, plots=plots, notes=tuple(result.notes),
                       unreliable=tuple(getattr(result, "unreliable", ())),
                       provenance=provenance, calibration=calibration, span_s=result.span_s, record_s=record_s,
                       generated_utc=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))


def session_report(options: EvaluationOptions, title: str | None = None, plots: bool = True,
                   on_warning: Callable[[str], None] | None = None) -> str:
    """The page of the session `options.input` (title by default from its file name); `StudioError` when it
    cannot be evaluated, or plots are asked for without matplotlib. `on_warning` is told what the page
    warns of that its reader should hear at once (timestamps that go back or repeat)."""
    from studio.analysis.plots import PlotsUnavailable

    result = evaluated(options)
    if on_warning is not None and result.time_warning:
        on_warning(result.time_warning)
    try:
        return report_page(options.input, result, title or f"Board evaluation: {Path(options.input).name}",
                           plots=plots)
    except PlotsUnavailable as exc:
        raise StudioError(f"{exc}; or use --no-plots") from exc


def plot_path_problem(path: str) -> str | None:
    """Why --plot PATH is not a plot file name (checked before the input is read), or None."""
    if Path(path).suffix.lower() not in PLOT_SUFFIXES:
        return f"--plot {path}: the file must end in .png or .html"
    return None


def plot_bytes(path: str, input_path: str, result: EvaluatedInput) -> bytes:
    """The content of OUT.png (one sheet) or OUT.html (the `studio report` page) for `--plot path`;
    `StudioError` for another suffix or without matplotlib."""
    from studio.analysis.plots import PlotsUnavailable, summary_png

    problem = plot_path_problem(path)
    if problem:
        raise StudioError(problem)
    try:
        if Path(path).suffix.lower() == ".png":
            return summary_png(result.ev, result.arrays)
        return report_page(input_path, result, f"Board evaluation: {Path(input_path).name}").encode("utf-8")
    except PlotsUnavailable as exc:
        raise StudioError(exc) from exc
