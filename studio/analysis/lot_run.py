"""`studio report`'s lot: the recordings named (files and folders), evaluated, and the lot page of them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from studio.analysis.evaluation import EvaluationOptions
from studio.analysis.lot import Lot, LotRun, evaluate_lot, find_recordings, make_lot
from studio.errors import StudioError


@dataclass(frozen=True, slots=True)
class LotReport:
    """A lot evaluated and its page."""

    lot: Lot
    page: str
    """The self-contained HTML page."""
    evaluated: int
    """Units with figures (the others have a row saying why not)."""


def lot_recordings(inputs: Sequence[str]) -> tuple[list[str], list[str]]:
    """The lot's files and a note per folder (`find_recordings`); `StudioError` for a folder without any."""
    found = find_recordings(inputs)
    if isinstance(found, str):
        raise StudioError(found)
    return found


def lot_report(paths: Sequence[str], notes: Sequence[str], options: EvaluationOptions, run: LotRun,
               title: str | None = None) -> LotReport:
    """Evaluates every unit and renders the page (title by default from the unit count); `StudioError`
    when the lot could not be run, or no unit at all could be evaluated."""
    from studio.analysis.lot_report import render_lot_html

    rows = evaluate_lot(paths, options, run)
    if isinstance(rows, str):
        raise StudioError(rows)
    errors = [r["error"] for r in rows if r["error"] is not None]
    if len(errors) == len(rows):
        # one reason for every unit is an option's fault (checked before any file is read): say it once
        if len(set(errors)) == 1:
            raise StudioError(errors[0])
        raise StudioError(f"none of the {len(rows)} units could be evaluated; the first: {errors[0]}")
    lot = make_lot(rows, notes)
    page = render_lot_html(lot, title or f"Lot evaluation: {len(rows)} units")
    return LotReport(lot, page, len(rows) - len(errors))
