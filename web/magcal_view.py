"""What the Mag cal tab shows: one obvious cue, the figures with honest ticks, the validity warning, the history.

Pure functions from snapshot parts to HTML, every text escaped: the panel puts them in its handles.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from studio.calibration.history import HardIronChange
from studio.calibration.live_check import MagCheckView
from studio.calibration.quality import READY_LIMITS
from studio.calibration.session import CalibrationView, state_label
from studio.magnetic_state import MagneticState
from web.markup import esc
from web.readout import magnetic_line_html

GREEN, RED, AMBER, GREY = "#2b8a3e", "#c92a2a", "#e67700", "#868e96"


def _figure(name: str, value: float | None, unit: str, passes: bool | None, limit: float | None) -> str:
    """One row; `passes` None: no verdict for this figure (no tick either way)."""
    if value is None or not math.isfinite(value):
        return f"<tr><td>{name}</td><td style='color:{GREY}'>–</td></tr>"
    if passes is None:
        return f"<tr><td>{name}</td><td>{value:.1f} {unit}</td></tr>"
    colour, mark = (GREEN, " ✓") if passes else (RED, " ✗")
    target = f" <span style='color:{GREY};font-weight:400'>(below {limit:g})</span>" if limit is not None else ""
    return f"<tr><td>{name}</td><td style='color:{colour};font-weight:600'>{value:.1f} {unit}{mark}{target}</td></tr>"


def cue_html(view: CalibrationView, check: MagCheckView | None, magnetic: MagneticState | None = None) -> str:
    """The one obvious cue at the top of the tab: ready, not yet, in use, foreign, or none; under it the
    readout's own magnetic line (`magnetic`, the snapshot's), so that the tab and the readout agree."""
    p = view.progress
    if check is not None and check.warn:
        colour, text = RED, "This calibration does not fit this board now"
    elif view.running and p.ready:
        colour, text = GREEN, "Ready: accept it"
    elif view.running:
        colour, text = AMBER, "Calibrating: keep turning the board"
    elif view.magnetic is not None and view.magnetic.is_calibrated:
        colour, text = GREEN if view.locked else "#1971c2", "Calibrated" + (" (accepted)" if view.locked else "")
    else:
        colour, text = GREY, "Not calibrated: press Start and turn the board through every orientation"
    return (f"<div data-studio-magcal='{esc(text.split(':')[0].lower())}' style='border-radius:6px;padding:8px 10px;"
            f"background:{colour};color:white;font-size:16px;font-weight:700'>{esc(text)}</div>"
            + ("" if magnetic is None else magnetic_line_html(magnetic, "font-size:13px;padding:2px 2px 0", "magcal")))


_FIGURES = (("Fit error", "fit_error_pct", "%", True), ("Gaps", "gaps_pct", "%", True),
            ("Variance", "variance_pct", "%", True), ("Wobble", "wobble_pct", "%", True),
            ("Field B", "field_ut", "µT", True), ("Inclination", "inclination_deg", "°", False))
"""The quality table's rows: name, the attribute (of a `MagCalProgress` and of a `MagCalibration` alike),
unit, and whether the live fit's figure gets a tick."""
_LIMITED = ("fit_error_pct", "gaps_pct", "variance_pct", "wobble_pct")
"""The figures whose ready limit the table names."""


def _shows_own_figures(view: CalibrationView) -> bool:
    """True for a calibration in use that no live fit of this session made (stored, the simulator's own)."""
    cal = view.magnetic
    return (not view.running and cal is not None and cal.is_calibrated
            and view.magnetic_origin not in (None, "live fit"))


def quality_html(view: CalibrationView) -> str:
    """The live quality figures against MotionCal's limits, and what is missing in plain sentences.

    A figure gets ✓ or ✗ only while the calibrator trusts it (`figure_passes`): while B is implausible or
    gaps exceed 50 % no figure gets a tick at all.
    """
    p, cal = view.progress, view.magnetic
    own = _shows_own_figures(view)
    # a stored (or the simulator's own) calibration: the empty live buffer's 100 % gaps would say nothing of
    # it; its own figures from when it was fitted do, without ticks (they are not judged again here).
    # An untrusted live fit (B implausible, gaps over 50 %) gets no tick either way: its figures mean nothing yet.
    source = cal if own else p
    passes: Mapping[str, bool] = p.figure_passes if p.figures_trusted and not own else {}
    rows = [_figure(name, getattr(source, key), unit, passes.get(key) if judged else None,
                    READY_LIMITS[key] if key in _LIMITED else None)
            for name, key, unit, judged in _FIGURES]
    if own:
        model, reasons, tail = f"{cal.model}-element", "", "figures from when it was fitted"
    else:
        model = f"{p.model}-element" if p.model else "none yet"
        missing = p.ready_reasons if view.running else ()
        reasons = "".join(f"<li>{esc(r)}</li>" for r in (*missing, *(r for r in p.reasons if r not in missing)))
        tail = f"{p.points} points"
    hard = "" if cal is None else (f"<div style='font-size:12px'>V = ({', '.join(f'{v:.1f}' for v in cal.hard_iron_ut)}) µT"
                                   f" · {tail}</div>")
    return (f"<div style='font-size:13px'><b>{esc(state_label(view))}</b> · model {model}"
            f"<table style='width:100%'>{''.join(rows)}</table>{hard}"
            + (f"<ul style='margin:4px 0 0 16px;padding:0;color:#a61e4d'>{reasons}</ul>" if reasons else "")
            + "</div>")


def warning_html(check: MagCheckView | None) -> str:
    """The validity check's verdict: a prominent warning with the figures and the reasons, or a quiet line."""
    if check is None:
        return ""
    c = check.check
    figures = []
    if c.field_ut is not None and c.cal_field_ut is not None:
        figures.append(f"|B| now {c.field_ut:.1f} µT, calibrated in {c.cal_field_ut:.1f} µT"
                       + (f" ({c.field_error_pct:.0f} % off)" if c.field_error_pct is not None else ""))
    if c.inclination_deg is not None and c.cal_inclination_deg is not None:
        figures.append(f"dip now {c.inclination_deg:.1f}°, calibrated at {c.cal_inclination_deg:.1f}°")
    if c.residual_fit_error_pct is not None:
        figures.append(f"residual fit {c.residual_fit_error_pct:.1f} %")
    line = esc(" · ".join(figures))
    if c.fits:
        return f"<div style='font-size:12px;color:{GREEN}'>The calibration in use fits the readings: {line}</div>"
    reasons = "".join(f"<li>{esc(r)}</li>" for r in c.reasons)
    if check.ignored:
        return (f"<div style='font-size:12px;color:{AMBER}'>In use although it does not fit (you chose to use it "
                f"anyway): {line}</div>")
    return (f"<div data-studio-mag-warning style='border:2px solid {RED};border-radius:6px;padding:6px 8px;"
            f"font-size:13px'><b style='color:{RED}'>The calibration in use does not fit this board now.</b>"
            f"<div>{line}</div><ul style='margin:4px 0 0 16px;padding:0'>{reasons}</ul>"
            f"<div style='color:{GREY}'>Recalibrate, or use it anyway if you know why.</div></div>")


def history_html(history: Sequence[Mapping[str, Any]], drift: Mapping[str, Any] | None,
                 change: HardIronChange | None) -> str:
    """The board's saved calibrations (`studio calibrations --json` entries), newest first, the change of V
    from the previous one (red above its limit) and the drift."""
    if not history:
        return f"<div style='font-size:12px;color:{GREY}'>No saved calibration for this board yet.</div>"
    rows = []
    for entry in list(history)[::-1][:8]:
        v = entry.get("hard_iron_ut") or ()
        rows.append(f"<tr><td>{esc(str(entry.get('saved_at', ''))[:16].replace('T', ' '))}</td>"
                    f"<td>{esc(entry.get('model', ''))}</td>"
                    f"<td>{esc(', '.join(f'{x:.1f}' for x in v))}</td>"
                    f"<td>{_num(entry.get('field_ut'))}</td><td>{_num(entry.get('fit_error_pct'))}</td></tr>")
    parts = [f"<table style='font-size:11px;width:100%'><tr><th>saved</th><th>model</th><th>V µT</th>"
             f"<th>B µT</th><th>fit %</th></tr>{''.join(rows)}</table>"]
    if change is not None:
        colour = RED if change.warning else GREY
        parts.append(f"<div style='font-size:12px;color:{colour}'>{esc(change.message)}</div>")
    if drift is not None and drift.get("hard_iron_ut_per_day") is not None:
        parts.append(f"<div style='font-size:12px;color:{GREY}'>hard-iron drift "
                     f"{drift['hard_iron_ut_per_day']:.2f} µT/day · largest step {_num(drift.get('max_step_ut'))} µT</div>")
    elif drift is not None and len(history) >= 2:
        parts.append(f"<div style='font-size:12px;color:{GREY}'>hard-iron drift: too recent to say (less than a "
                     f"day of calibrations) · largest step {_num(drift.get('max_step_ut'))} µT</div>")
    return "".join(parts)


def _num(value: Any) -> str:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return "–"
    return f"{v:.1f}" if math.isfinite(v) else "–"
