"""The board evaluation report: one self-contained HTML page (tables plus embedded PNG plots) for a session.

`render_html(ev, arrays, title)` returns the page as a string; nothing is fetched when it is opened
(no scripts, no external styles, images inlined as base64 data URIs), so it can be mailed or attached
to an issue as is. Plots need matplotlib; without it (`plots=False`) the page has the tables only.
"""

from __future__ import annotations

import base64
import html
import math
from typing import Any

from studio.analysis.noise import AXES
from studio.analysis.session import BoardEvaluation, SessionArrays, session_summary

_STYLE = """
body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;margin:2em auto;max-width:1100px;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f3f3f3}td.k,th.k{text-align:left}.pass{color:#186a1e;font-weight:600}
.fail{color:#b00020;font-weight:600}.na{color:#777}img{max-width:100%;border:1px solid #eee}
ul.notes li{color:#8a5a00}
"""

FIELD_LABELS: dict[str, str] = {
    "mean_g": "mean (g)", "std_g": "std (g)", "noise_density_ug_rthz": "noise density (µg/√Hz)",
    "bias_instability_ug": "bias instability (µg)", "vrw_mps_rthr": "velocity random walk (m/s/√h)",
    "temp_slope_mg_per_c": "temperature drift (mg/°C)",
    "mean_dps": "mean (°/s)", "std_dps": "std (°/s)", "noise_density_mdps_rthz": "noise density (mdps/√Hz)",
    "arw_deg_rthr": "angle random walk (°/√h)", "bias_instability_dph": "bias instability (°/h)",
    "rrw_dph_rthr": "rate random walk (°/h/√h)", "temp_slope_dps_per_c": "temperature drift (°/s/°C)",
    "mean_ut": "mean (µT)", "std_ut": "std (µT)", "noise_density_nt_rthz": "noise density (nT/√Hz)",
    "bias_instability_nt": "bias instability (nT)", "temp_slope_ut_per_c": "temperature drift (µT/°C)",
    "mean_pa": "mean (Pa)", "std_pa": "std (Pa)", "noise_density_pa_rthz": "noise density (Pa/√Hz)",
    "bias_instability_pa": "bias instability (Pa)", "temp_slope_pa_per_c": "temperature drift (Pa/°C)",
}

TIMING_LABELS: tuple[tuple[str, str, float], ...] = (
    ("rate_hz", "measured rate (Hz, missing samples counted in)", 1.0),
    ("nominal_rate_hz", "nominal rate (Hz, median period)", 1.0),
    ("period_mean_s", "mean period (ms)", 1e3),
    ("period_std_s", "period jitter, std (µs)", 1e6),
    ("period_min_s", "shortest period (ms)", 1e3),
    ("period_max_s", "longest period (ms)", 1e3),
    ("gaps", "gaps (periods > 1.5× nominal)", 1.0),
    ("missing_samples", "samples missing in the gaps", 1.0),
    ("dropped_seq", "dropped sequence numbers", 1.0),
    ("out_of_order", "out-of-order timestamps", 1.0),
    ("duplicate_timestamps", "duplicate timestamps", 1.0),
    ("drift_ppm", "board clock vs host (ppm, + = board fast)", 1.0),
    ("duration_s", "duration (s)", 1.0),
)


def _fmt(v: Any, scale: float = 1.0) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(int(v * scale)) if scale == 1.0 else f"{v * scale:.4g}"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "–"
        x = v * scale
        return f"{x:.6g}" if abs(x) >= 1000 else f"{x:.4g}"
    return html.escape(str(v))


def _img(png: bytes, alt: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return f'<p><img alt="{html.escape(alt)}" src="data:image/png;base64,{data}"></p>'


def _verdict(passed: bool | None) -> str:
    if passed is None:
        return '<span class="na">n/a</span>'
    return '<span class="pass">PASS</span>' if passed else '<span class="fail">FAIL</span>'


def _sensor_table(name: str, obj: dict[str, Any]) -> str:
    vector = isinstance(obj.get(next(iter(obj))), list)
    head = "".join(f"<th>{a}</th>" for a in (AXES if vector else ("value",)))
    rows = [f'<tr><th class="k">{html.escape(name)}</th>{head}</tr>']
    for key, label in FIELD_LABELS.items():
        if key not in obj:
            continue
        vals = obj[key] if isinstance(obj[key], list) else [obj[key]]
        rows.append(f'<tr><td class="k">{html.escape(label)}</td>' + "".join(f"<td>{_fmt(v)}</td>" for v in vals)
                    + "</tr>")
    rows.append(f'<tr><td class="k">rate (Hz) / samples</td><td colspan="{3 if vector else 1}">'
                f'{_fmt(obj.get("rate_hz"))} / {_fmt(obj.get("samples"))}</td></tr>')
    return "<table>" + "".join(rows) + "</table>"


def render_html(ev: BoardEvaluation, arrays: SessionArrays, title: str = "Board evaluation",
                plots: bool = True, notes: tuple[str, ...] = ()) -> str:
    """The report page. `plots=False` leaves out the figures (no matplotlib needed); `notes` are shown
    with the evaluation's own caveats."""
    out = ev.to_json()
    summary = session_summary(arrays)
    parts = [f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
             f"<style>{_STYLE}</style></head><body><h1>{html.escape(title)}</h1>"]
    readings = ", ".join(f"{k} {v}" for k, v in summary["readings"].items() if v)
    parts.append(f"<p>{summary['samples']} samples over {_fmt(summary['duration_s'])} s of board time "
                 f"({html.escape(readings or 'no sensor readings')}); temperature span "
                 f"{_fmt(summary['temperature_span_c'])} °C.</p>")

    if ev.checks:
        parts.append("<h2>Against the datasheet</h2><table><tr><th class=\"k\">figure</th><th>limit</th>"
                     "<th>measured</th><th>verdict</th><th class=\"k\">source</th></tr>")
        for c in ev.checks:
            measured = ", ".join(_fmt(v) for v in c.measured)
            parts.append(f'<tr><td class="k">{html.escape(c.key)}</td><td>{_fmt(c.limit)}</td><td>{measured}</td>'
                         f'<td>{_verdict(c.passed)}</td><td class="k">{html.escape(c.source)}: '
                         f'{html.escape(c.note)}</td></tr>')
        parts.append(f"</table><p>A figure passes when every axis is at or below the limit + "
                     f"{ev.tolerance_pct:g} %.</p>")

    parts.append("<h2>Noise</h2>")
    for name in ev.sensors:
        parts.append(_sensor_table(name, out[name]))
    notes = list(notes) + [n for name in ev.sensors for n in out[name]["notes"]] + list(out["timing"]["notes"])

    parts.append("<h2>Timing</h2><table>")
    for key, label, scale in TIMING_LABELS:
        parts.append(f'<tr><td class="k">{html.escape(label)}</td><td>{_fmt(out["timing"].get(key), scale)}</td></tr>')
    parts.append("</table>")
    if ev.sensor_timing:
        parts.append("<table><tr><th class=\"k\">sensor</th><th>rate (Hz)</th><th>jitter (µs)</th><th>gaps</th></tr>")
        for name, st in ev.sensor_timing.items():
            parts.append(f'<tr><td class="k">{html.escape(name)}</td><td>{_fmt(st.rate_hz)}</td>'
                         f'<td>{_fmt(st.period_std_s, 1e6)}</td><td>{st.gaps}</td></tr>')
        parts.append("</table>")
    if notes:
        parts.append("<h2>Notes</h2><ul class=\"notes\">" + "".join(f"<li>{html.escape(n)}</li>" for n in notes)
                     + "</ul>")

    if plots and ev.sensors:
        from studio.analysis import plots as p

        parts.append("<h2>Plots</h2>")
        parts.append(_img(p.series_png(ev, arrays), "readings over time"))
        parts.append(_img(p.psd_png(ev), "noise spectra"))
        parts.append(_img(p.allan_png(ev), "Allan deviation"))
        parts.append(_img(p.timing_png(ev, arrays), "sample periods and clock offset"))
    elif plots:
        parts.append("<p>No sensor had enough readings to plot.</p>")
    parts.append("<p class=\"na\">Noise density: one-sided Welch PSD over 10–80 % of Nyquist. Random walk: the "
                 "−1/2-slope Allan line at τ = 1 s; bias instability: Allan minimum / 0.664 (IEEE Std 952). "
                 "See docs/board-evaluation.md.</p></body></html>")
    return "".join(parts)
