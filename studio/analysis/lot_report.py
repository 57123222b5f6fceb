"""The lot report: one self-contained HTML page of a `Lot` (a row per unit, the spread, the pass rates, notes).

`render_lot_html(lot, title)` returns the page as a string. Like the single-board page it has no
scripts and fetches nothing; every text that comes from a recording (unit names, errors, notes) is
escaped. There are no plots: a lot is read as tables.
"""

from __future__ import annotations

import html
from typing import Any, Callable, Mapping

from studio.analysis.lot import Lot
from studio.analysis.noise import AXES
from studio.analysis.report import _STYLE, FIELD_LABELS, _fmt, check_verdict, verdict_html

KEY_FIGURES: tuple[tuple[str, str], ...] = (
    ("accel", "noise_density_ug_rthz"), ("accel", "std_g"),
    ("gyro", "noise_density_mdps_rthz"), ("gyro", "arw_deg_rthr"), ("gyro", "bias_instability_dph"),
    ("gyro", "std_dps"),
    ("mag", "noise_density_nt_rthz"), ("mag", "std_ut"),
    ("pressure", "noise_density_pa_rthz"), ("pressure", "std_pa"),
)
"""The per-unit table's columns (sensor, figure), shown when some unit measured them."""

TIMING_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("rate_hz", "rate (Hz)", 1.0),
    ("period_std_s", "period jitter, std (µs)", 1e6),
    ("period_max_s", "longest period (ms)", 1e3),
    ("gaps", "gaps", 1.0),
    ("missing_samples", "samples missing in the gaps", 1.0),
    ("dropped_seq", "dropped sequence numbers", 1.0),
    ("drift_ppm", "board clock vs host (ppm)", 1.0),
)
"""Timing figures: key, label with unit, scale from the JSON's unit to the label's."""

_ROW_TIMING = ("rate_hz", "gaps")
"""The timing figures the per-unit table shows (the spread table shows all of TIMING_COLUMNS)."""


_LOT_STYLE = (".wide{overflow-x:auto}table.units td{white-space:nowrap;vertical-align:top}"
              "table.units td.fail,table.units td.v{white-space:normal}table.units th{max-width:9em}"
              "@page{size:A4;margin:12mm}@media print{.wide{overflow:visible}body{font-size:10pt}"
              "table.units td.k{white-space:normal;overflow-wrap:anywhere;max-width:10em}}")
"""Printed, a lot report is A4 portrait: its per-unit columns come in groups (`COLUMNS_PER_TABLE`) that fit."""

COLUMNS_PER_TABLE = 6
"""Figure, timing and verdict columns per per-unit table (each repeats the unit column): six columns of
three-line values fit the 186 mm of an A4 page with 12 mm margins, however many figures a lot has."""


def _e(text: Any) -> str:
    return html.escape(str(text))


def _values(raw: Any, scale: float = 1.0) -> str:
    """One cell: a figure, or its three axes one per line (x, y, z), so that a row of many figures stays narrow."""
    vals = raw if isinstance(raw, list) else [raw]
    return "<br>".join(_fmt(v, scale) for v in vals)


def _figure_label(sensor: str, field: str) -> str:
    return f"{sensor} {FIELD_LABELS.get(field, field)}"


def _unit_columns(lot: Lot) -> list[tuple[str, Callable[[Mapping[str, Any]], str]]]:
    """The per-unit table's columns after the unit's name: (header HTML, row → cell HTML)."""
    good = [r for r in lot.rows if r["error"] is None]
    figures = [(s, f) for s, f in KEY_FIGURES if any(f in r["figures"].get(s, {}) for r in good)]
    timing = [t for t in TIMING_COLUMNS if t[0] in _ROW_TIMING]
    limits = {p["key"]: p["limit"] for p in lot.pass_rates}

    def span(r: Mapping[str, Any]) -> str:
        s = r.get("span_s")
        return f"<td>{_fmt(s[0])}–{_fmt(s[1])}</td>" if s else "<td>–</td>"

    def verdict(r: Mapping[str, Any], key: str) -> str:
        v = next((check_verdict(c) for c in r["checks"] if c["key"] == key), None)
        return f'<td class="v">{verdict_html(v)}</td>'

    cols: list[tuple[str, Callable[[Mapping[str, Any]], str]]] = [("<th>span evaluated (s)</th>", span)]
    cols += [(f"<th>{_e(_figure_label(s, f))}<br><span class=\"na\">x, y, z</span></th>"
              if s != "pressure" else f"<th>{_e(_figure_label(s, f))}</th>",
              lambda r, s=s, f=f: f"<td>{_values(r['figures'].get(s, {}).get(f))}</td>") for s, f in figures]
    cols += [(f"<th>{_e(label)}</th>",
              lambda r, k=k, scale=scale: f"<td>{_values(r['figures'].get('timing', {}).get(k), scale)}</td>")
             for k, label, scale in timing]
    cols += [(f"<th>{_e(_figure_label(*key.partition('.')[::2]))} ≤ {_fmt(limits[key])}</th>",
              lambda r, key=key: verdict(r, key)) for key in limits]
    return cols


def _unit_table(lot: Lot) -> str:
    """The per-unit tables: the columns in groups of `COLUMNS_PER_TABLE`, each table led by the unit's name,
    so that a lot checked against many figures keeps every column on a printed page (on screen a group
    that is still too wide scrolls in its own box)."""
    columns = _unit_columns(lot)
    groups = [columns[i:i + COLUMNS_PER_TABLE] for i in range(0, len(columns), COLUMNS_PER_TABLE)]
    out = []
    for group in groups:
        rows = ['<div class="wide"><table class="units"><tr><th class="k">unit</th>'
                + "".join(head for head, _ in group) + "</tr>"]
        for r in lot.rows:
            cells = [f'<td class="k">{_e(r["unit"])}</td>']
            if r["error"] is not None:
                cells.append(f'<td class="k fail" colspan="{len(group)}">could not be evaluated: {_e(r["error"])}</td>')
            else:
                cells += [cell(r) for _, cell in group]
            rows.append("<tr>" + "".join(cells) + "</tr>")
        out.append("".join(rows) + "</table></div>")
    return "".join(out)


def _spread_rows(label: str, stats: Mapping[str, Any], scale: float = 1.0) -> list[str]:
    vector = isinstance(stats["n"], list)
    out = []
    for i, axis in enumerate(AXES if vector else ("",)):
        pick = (lambda k: stats[k][i]) if vector else (lambda k: stats[k])
        out.append(f'<tr><td class="k">{_e(label)}</td><td>{axis}</td><td>{pick("n")}</td>'
                   f'<td>{_fmt(pick("mean"), scale)}</td><td>{_fmt(pick("std"), scale)}</td>'
                   f'<td>{_fmt(pick("worst"), scale)}</td><td class="k">{_e(pick("worst_unit") or "–")}</td></tr>')
    return out


def _spread_table(spread: Mapping[str, Any]) -> str:
    rows = ['<table><tr><th class="k">figure</th><th>axis</th><th>units</th><th>mean</th><th>std</th>'
            '<th>worst |value|</th><th class="k">worst unit</th></tr>']
    for sensor, fields in spread.items():
        if sensor == "timing":
            continue
        for field, stats in fields.items():
            rows += _spread_rows(_figure_label(sensor, field), stats)
    for key, label, scale in TIMING_COLUMNS:
        if key in spread.get("timing", {}):
            rows += _spread_rows(f"timing {label}", spread["timing"][key], scale)
    return "".join(rows) + "</table>"


def _pass_table(lot: Lot) -> str:
    rows = ['<table><tr><th class="k">figure</th><th>limit</th><th>passed / checked</th><th>pass rate</th>'
            '<th>inconclusive</th><th>not measured</th><th class="k">failed units</th><th class="k">source</th></tr>']
    for p in lot.pass_rates:
        rate = "–" if p["rate"] is None else f"{100 * p['rate']:.0f} %"
        rows.append(f'<tr><td class="k">{_e(_figure_label(*p["key"].partition(".")[::2]))}</td><td>{_fmt(p["limit"])} (+{_fmt(p["tolerance_pct"])} %)'
                    f'</td><td>{p["passed"]} / {p["checked"]}</td><td>{rate}</td><td>{p.get("inconclusive", 0)}</td><td>{p["unmeasured"]}</td>'
                    f'<td class="k">{_e(", ".join(p["failed_units"]) or "–")}</td><td class="k">{_e(p["source"])}'
                    "</td></tr>")
    return "".join(rows) + "</table>"


def render_lot_html(lot: Lot, title: str = "Lot evaluation") -> str:
    """The lot page: per-unit table, pass rates (when there are datasheet checks), spread, notes."""
    evaluated = sum(r["error"] is None for r in lot.rows)
    parts = [f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{_e(title)}</title>'
             f"<style>{_STYLE}{_LOT_STYLE}</style></head><body><h1>{_e(title)}</h1>"
             f"<p>{len(lot.rows)} units, {evaluated} evaluated.</p>"
             "<h2>Units</h2>", _unit_table(lot)]
    if lot.pass_rates:
        parts += ["<h2>Pass rates against the datasheet</h2>", _pass_table(lot)]
    parts += ["<h2>Spread across the units</h2>", _spread_table(lot.spread),
              '<p class="na">Mean and standard deviation (n − 1) over the units that measured a figure; '
              "worst is the largest |value|, since datasheet figures are limits. See docs/board-evaluation.md."
              "</p>"]
    if lot.notes:
        parts.append('<h2>Notes</h2><ul class="notes">' + "".join(f"<li>{_e(n)}</li>" for n in lot.notes) + "</ul>")
    parts.append("</body></html>")
    return "".join(parts)
