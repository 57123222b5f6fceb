"""The board evaluation report: one self-contained HTML page a lab can file, for one session.

`render_html(ev, arrays, title, ...)` returns the page as a string: where the session came from (device,
board, firmware, host, date, duration, notes, markers: `studio.analysis.provenance`), the calibration in
use and whether it fits the session (`studio.analysis.calibration_review`), the datasheet verdict with
limit, measured value, margin and the tolerance used, the noise figures with their intervals, the timing
health, the caveats, and the plots. Nothing is fetched when it is opened (no scripts, no external
styles, images inlined as base64 data URIs), so it can be mailed, attached to an issue or printed to
PDF from a browser as is. Every text that comes from data is `html.escape`d. Plots need matplotlib;
without it (`plots=False`) the page has the tables only, and a plot that cannot be drawn is a sentence
saying why.

The plain-text labels (`FIELD_LABELS`, `TIMING_LABELS`, `figure_label`, `check_texts`) are shared with
`studio noise`'s terminal table, so the two never name a figure differently.
"""

from __future__ import annotations

import base64
import html
import math
from datetime import datetime, timedelta, timezone
from typing import Any, Mapping

from studio.analysis.noise import AXES
from studio.analysis.session import BoardEvaluation, SessionArrays, session_summary

_STYLE = """
body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;margin:2em auto;max-width:1100px;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f3f3f3}td.k,th.k{text-align:left}table.allan{font-size:.75em}.allans{display:flex;flex-wrap:wrap;gap:0 .8em}.pass{color:#186a1e;font-weight:600}
.fail{color:#b00020;font-weight:600}.inc{color:#8a5a00;font-weight:600}.na{color:#777}img{max-width:100%;border:1px solid #eee}
ul.notes li{color:#8a5a00}.ci{color:#555;font-size:.85em}.user{white-space:pre-wrap;background:#fafafa;
border-left:3px solid #ccc;padding:.3em .8em}
@media print{body{margin:0;max-width:none}h2{break-after:avoid}table,img{break-inside:avoid}}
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

SENSOR_NAMES: dict[str, str] = {"accel": "accelerometer", "gyro": "gyroscope", "mag": "magnetometer",
                                "pressure": "pressure"}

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


def figure_label(key: str) -> str:
    """`gyro.noise_density_mdps_rthz` → "gyroscope noise density (mdps/√Hz)" (plain text)."""
    sensor, _, name = key.partition(".")
    return f"{SENSOR_NAMES.get(sensor, sensor)} {FIELD_LABELS.get(name, name)}"


def interval_text(obj: Mapping[str, Any], key: str, axis: int | None) -> str | None:
    """"lo–hi" of a figure from its `<key>_lo`/`<key>_hi` entries, "–" when they exist but hold no number,
    None when the evaluation gives no interval for this figure at all (plain text)."""
    if f"{key}_lo" not in obj and f"{key}_hi" not in obj:
        return None

    def end(name: str) -> Any:
        v = obj.get(name)
        if isinstance(v, list):
            v = v[axis] if axis is not None and axis < len(v) else None
        return v if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None

    lo, hi = end(f"{key}_lo"), end(f"{key}_hi")
    return "–" if lo is None or hi is None else f"{_fmt(float(lo))}–{_fmt(float(hi))}"


VERDICT_TEXTS = {"pass": "PASS", "fail": "FAIL", "inconclusive": "inconclusive (needs a longer record)", None: "n/a"}


def check_verdict(c: Any) -> str | None:
    """A check's verdict ("pass", "fail", "inconclusive", None), from a `Check` or its JSON object (older
    objects without `verdict` from `passed`)."""
    get = c.get if isinstance(c, Mapping) else (lambda k, d=None: getattr(c, k, d))
    v = get("verdict")
    if v is None and get("passed") is not None:
        v = "pass" if get("passed") else "fail"
    return v


def decided_by_text(c: Any) -> str:
    """How long a record would decide an inconclusive check, in words ("" when it is decided)."""
    if check_verdict(c) != "inconclusive":
        return ""
    if getattr(c, "needed_s", None) is None:
        return "the still span is too short for this figure" if "too short" in str(getattr(c, "note", "")) else ""
    need = c.needed_s
    if not math.isfinite(need):
        return "the figure sits on its limit: no record length decides it"
    return f"a still record of about {_duration(need)} would decide it (this one: {_duration(c.record_s)})"


def interval_of_check(c: Any) -> str:
    """The worst axis's |figure| interval the verdict was judged on, "lo–hi" ("–" when judged on the value)."""
    ivs = [iv for iv in getattr(c, "intervals", ()) if iv is not None]
    if not ivs:
        return "–"
    lo, hi = max(ivs, key=lambda iv: iv[1])
    return f"{_fmt(float(lo))}–{_fmt(float(hi))}"


def check_texts(c: Any) -> dict[str, str]:
    """A datasheet check's cells as plain text: verdict, limit, measured, worst, margin, tolerance, the
    interval judged on and how long a record would decide an inconclusive one."""
    return {
        "verdict": VERDICT_TEXTS[check_verdict(c)],
        "interval": interval_of_check(c),
        "decided_by": decided_by_text(c),
        "limit": _fmt(c.limit),
        "measured": ", ".join(_fmt(v) for v in c.measured),
        "worst": _fmt(c.worst),
        "margin": _fmt(c.margin),
        "margin_pct": "–" if c.margin_pct is None else f"{c.margin_pct:+.1f} %",
        "tolerance": f"{c.tolerance_pct:g} %",
    }


def _img(png: bytes, alt: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return f'<p><img alt="{html.escape(alt)}" src="data:image/png;base64,{data}"></p>'


def verdict_html(verdict: str | None) -> str:
    """A verdict as a coloured HTML cell text."""
    cls = {"pass": "pass", "fail": "fail", "inconclusive": "inc"}.get(verdict or "", "na")
    return f'<span class="{cls}">{_esc(VERDICT_TEXTS[verdict])}</span>'


def _esc(text: str) -> str:
    return html.escape(text)


def _kv_table(rows: list[tuple[str, str]]) -> str:
    """A two-column table; both columns are already escaped HTML."""
    return "<table>" + "".join(f'<tr><td class="k">{k}</td><td class="k">{v}</td></tr>' for k, v in rows) + "</table>"


def figure_cells(obj: dict[str, Any], key: str, vector: bool) -> list[tuple[str, str | None]]:
    """(value, confidence interval or None) texts of figure `key` of a sensor's JSON object, one per axis
    (one for a scalar sensor)."""
    vals = obj[key] if isinstance(obj[key], list) else [obj[key]]
    return [(_fmt(v), interval_text(obj, key, i if vector else None)) for i, v in enumerate(vals)]


def _sensor_table(name: str, obj: dict[str, Any], unreliable: tuple[str, ...] = ()) -> str:
    vector = isinstance(obj.get(next(iter(obj))), list)
    head = "".join(f"<th>{a}</th>" for a in (AXES if vector else ("value",)))
    rows = [f'<tr><th class="k">{_esc(SENSOR_NAMES.get(name, name))}</th>{head}</tr>']
    for key, label in FIELD_LABELS.items():
        if key not in obj:
            continue
        cells = [f"<td>{value}" + ("" if interval is None else f'<br><span class="ci">{_esc(interval)}</span>')
                 + "</td>" for value, interval in figure_cells(obj, key, vector)]
        flag = ' <span class="fail">(unreliable: the still span is too short)</span>' if key in unreliable else ""
        rows.append(f'<tr><td class="k">{_esc(label)}{flag}</td>' + "".join(cells) + "</tr>")
    band = obj.get("density_band_hz")
    if isinstance(band, list) and len(band) == 2:
        rows.append(f'<tr><td class="k">noise density band (Hz)</td><td colspan="{3 if vector else 1}">'
                    f"{_fmt(band[0])}–{_fmt(band[1])}</td></tr>")
    rows.append(f'<tr><td class="k">rate (Hz) / samples</td><td colspan="{3 if vector else 1}">'
                f'{_fmt(obj.get("rate_hz"))} / {_fmt(obj.get("samples"))}</td></tr>')
    return "<table>" + "".join(rows) + "</table>"


def _when(started_utc: str | None, at_s: float) -> str | None:
    """Wall-clock UTC of a moment `at_s` after the recording's start, or None when the start is unknown."""
    if not started_utc or not math.isfinite(at_s):
        return None
    try:
        start = datetime.strptime(started_utc, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=timezone.utc)
    except ValueError:
        return None
    return (start + timedelta(seconds=at_s)).strftime("%Y-%m-%d %H:%M:%S UTC")


def _duration(seconds: float | None) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "–"
    if seconds < 120:
        return f"{seconds:.3g} s" if seconds < 10 else f"{seconds:.1f} s"
    return f"{seconds:.0f} s ({seconds / 60:.1f} min)"


def _session_section(prov: Any, summary: dict[str, Any], span_s: tuple[float, float] | None,
                     record_s: tuple[float, float] | None) -> str:
    parts = ["<h2>Session</h2>"]
    if prov is None:
        parts.append("<p>Where this session came from is not known: the page was made from the readings "
                     "alone, without the file.</p>")
        prov_unknown = "unknown"
    else:
        prov_unknown = "unknown" if prov.source != "recording" else "not recorded"
        if prov.unknown_reason:
            parts.append(f"<p>{_esc(prov.unknown_reason[0].upper() + prov.unknown_reason[1:])}.</p>")

    def known(value: Any) -> str:
        return _esc(str(value)) if value not in (None, "") else f'<span class="na">{prov_unknown}</span>'

    rows: list[tuple[str, str]] = []
    if prov is not None:
        board = None
        if prov.board_name or prov.board_id is not None:
            board = prov.board_name or "board"
            if prov.board_id is not None:
                board += f", id {prov.board_id}"
                board += " (names the model, not the unit)" if prov.board_id_is_unique is False else ""
            if prov.shield_id is not None:
                board += f", shield {prov.shield_id}"
        firmware = prov.firmware or None
        if prov.firmware_build is not None:
            firmware = f"{firmware} (build {prov.firmware_build})" if firmware else f"build {prov.firmware_build}"
        started = None
        if prov.started_utc:
            started = _when(prov.started_utc, 0.0) or prov.started_utc
        rows += [("file", _esc(prov.file_name)), ("device", known(prov.device)), ("dialect", known(prov.dialect)),
                 ("board", known(board)), ("firmware", known(firmware)), ("host", known(prov.host)),
                 ("recorded (start)", known(started))]
        if prov.source == "recording":
            rows.append(("recorded for (host clock)", known(_duration(prov.recorded_s)
                                                           if prov.recorded_s is not None else None)))
    extent = None if record_s is None else record_s[1] - record_s[0]
    rows.append(("duration (board time)", _esc(_duration(extent)) if extent is not None
                 else _esc(_duration(summary["duration_s"]))))
    if span_s is not None:
        rows.append(("evaluated span (board time from the first sample)",
                     _esc(f"{span_s[0]:.1f}–{span_s[1]:.1f} s ({_duration(span_s[1] - span_s[0])})")))
    readings = ", ".join(f"{SENSOR_NAMES[k]} {v}" for k, v in summary["readings"].items() if v)
    rows.append(("samples evaluated", _esc(f"{summary['samples']} ({readings or 'no sensor readings'})")))
    rows.append(("temperature span (°C)", _fmt(summary["temperature_span_c"])))
    if prov is not None and prov.source == "recording":
        rows.append(("studio version", known(prov.studio_version)))
        ended = "yes" if prov.clean_end else "no: it was cut short (replays up to its last flush)"
        damage = f"; {prov.damaged_records} damaged stretches skipped" if prov.damaged_records else ""
        rows.append(("closed cleanly", _esc(ended + damage)))
    parts.append(_kv_table(rows))
    if prov is not None:
        parts += [f"<p class=\"na\">{_esc(p)}</p>" for p in prov.problems]
    return "".join(parts)


def _notes_and_markers(prov: Any) -> str:
    if prov is None or prov.source != "recording":
        return ""
    parts = ["<h2>Notes and markers</h2>"]
    parts.append(f'<div class="user">{_esc(prov.notes)}</div>' if prov.notes
                 else "<p>No notes were written with this recording.</p>")
    if not prov.markers:
        parts.append("<p>No markers, gaps or link events were recorded.</p>")
        return "".join(parts)
    parts.append('<table><tr><th>time from start (s)</th><th class="k">wall clock</th><th class="k">kind</th>'
                 '<th class="k">text</th></tr>')
    for m in prov.markers:
        parts.append(f'<tr><td>{_fmt(m.at_s)}</td><td class="k">{_esc(_when(prov.started_utc, m.at_s) or "–")}</td>'
                     f'<td class="k">{_esc(m.kind)}</td><td class="k">{_esc(m.text)}</td></tr>')
    parts.append("</table><p class=\"na\">Times are the host's, from the start of the recording.</p>")
    return "".join(parts)


def _calibration_section(review: Any) -> str:
    parts = ["<h2>Calibration</h2>"]
    if review is None:
        return parts[0] + "<p>The calibration in use is not known for this page.</p>"
    if review.recorded:
        rows = []
        mag = review.magnetic
        if mag is not None:
            v = mag.get("hard_iron_ut")
            hard = ", ".join(_fmt(float(c)) for c in v) if isinstance(v, list) and all(
                isinstance(c, (int, float)) for c in v) else "–"
            rows.append(("magnetic", _esc(f"{mag.get('model', '?')}-element, hard iron V = [{hard}] µT, "
                                          f"B = {_fmt(mag.get('field_ut'))} µT, fit error "
                                          f"{_fmt(mag.get('fit_error_pct'))} %")))
        else:
            rows.append(("magnetic", "none (raw readings)"))
        rows.append(("accelerometer", _esc(accel_text(review.accel))))
        rows.append(("gyroscope", "in use" if review.gyro is not None else "none"))
        parts.append(_kv_table(rows))
    c = review.check
    if c is not None:
        parts.append(_kv_table([
            ("field after calibration", _esc(f"{_fmt(c.field_ut)} µT (the calibration's B: "
                                             f"{_fmt(c.cal_field_ut)} µT, {_fmt(c.field_error_pct)} % off)")),
            ("residual about the calibrated sphere", _esc(f"{_fmt(c.residual_fit_error_pct)} %")),
            ("dip angle", _esc(f"{_fmt(c.inclination_deg)}° (the calibration's: {_fmt(c.cal_inclination_deg)}°)")),
            ("readings used / spread of direction", _esc(f"{c.points_used} / {_fmt(review.spread_deg)}°")),
        ]))
    cls = {True: "pass", False: "fail", None: "na"}[review.fits]
    parts.append(f'<p class="{cls}">{_esc(review.verdict)}</p>')
    return "".join(parts)


def accel_text(accel: Mapping[str, Any] | None) -> str:
    """The accelerometer calibration in use, with its fit residuals in-sample and leave-one-out when the
    recording carries them (plain text)."""
    if accel is None:
        return "none"
    text = f"in use ({accel.get('model', '?')}-element)"
    res, loo = accel.get("residual_mg"), accel.get("residual_loo_mg")
    if isinstance(res, (int, float)):
        text += (f", fit residual {_fmt(float(res))} mg rms in-sample, "
                 f"{_fmt(float(loo)) + ' mg' if isinstance(loo, (int, float)) else '–'} leave-one-out")
    else:
        text += "; its fit residuals were not recorded"
    return text


NOISE_TYPES = {2: "white PM", 1: "flicker PM", 0: "white (random walk)", -1: "flicker (bias instability)",
               -2: "random walk (rate random walk)"}
"""The power-law noise types by α (S(f) ∝ f^α of the rate): for a gyro, white is angle random walk."""


def allan_table(name: str, noise: Any) -> str:
    """One sensor's Allan deviation per τ: σ, its bounds, Greenhall's EDF and the noise type, a table per
    axis (side by side where the page is wide enough, one under the other where it is not)."""
    unit = {"g": "g", "dps": "°/s", "ut": "µT", "pa": "Pa"}.get(noise.axes[0].unit, noise.axes[0].unit)
    labels = AXES if len(noise.axes) == 3 else ("",)
    tables = []
    for label, a in zip(labels, noise.axes):
        rows = [f'<table class="allan"><tr><th colspan="5" class="k">{_esc(SENSOR_NAMES.get(name, name))} '
                f"{label}</th></tr><tr><th>τ (s)</th><th>σ ({_esc(unit)})</th><th>bounds</th><th>EDF</th>"
                '<th class="k">noise type</th></tr>']
        for i, tau in enumerate(a.taus_s):
            alpha = a.alpha[i]
            kind = NOISE_TYPES.get(int(alpha), "–") if math.isfinite(alpha) else "–"
            rows.append(f"<tr><td>{_fmt(float(tau))}</td><td>{_fmt(float(a.adev[i]))}</td>"
                        f"<td>{_fmt(float(a.adev_lo[i]))}–{_fmt(float(a.adev_hi[i]))}</td>"
                        f'<td>{_fmt(float(a.edf[i]))}</td><td class="k">{_esc(kind)}</td></tr>')
        tables.append("".join(rows) + "</table>")
    return '<div class="allans">' + "".join(tables) + "</div>"


def _allan_section(ev: BoardEvaluation) -> str:
    from studio.analysis.noise import NoiseParams

    with_curve = [(n, s) for n, s in ev.sensors.items() if len(s.axes[0].taus_s)]
    if not with_curve:
        return ""
    level = NoiseParams().confidence.confidence
    return ("<h2>Allan deviation</h2>"
            f"<p class=\"na\">Overlapping Allan deviation; bounds at {100 * level:.0f} % from Greenhall's "
            "equivalent degrees of freedom (EDF) and the χ² law; the noise type is the lag-1 autocorrelation "
            "identification at each τ (carried from the nearest τ where too few blocks remain).</p>"
            + "".join(allan_table(n, s) for n, s in with_curve))


def conditions(arrays: SessionArrays) -> dict[str, Any]:
    """The test conditions of the evaluated span: temperature (mean, min, max °C) and pressure (mean Pa),
    None where not recorded."""
    import numpy as np

    def stats(v: Any) -> dict[str, float] | None:
        v = np.asarray(v, dtype=float)
        v = v[np.isfinite(v)]
        return None if not len(v) else {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}

    return {"temperature_c": stats(arrays.temperature_c), "pressure_pa": stats(arrays.pressure_pa)}


def _conditions_section(arrays: SessionArrays, span_s: tuple[float, float] | None) -> str:
    c = conditions(arrays)
    t = c["temperature_c"]
    temp = (f"{_fmt(t['mean'])} °C (from {_fmt(t['min'])} to {_fmt(t['max'])} °C over the span)" if t
            else "not recorded (the board sent no temperature)")
    p = c["pressure_pa"]
    rows = [("temperature", _esc(temp)),
            ("pressure", _esc(f"{_fmt(p['mean'])} Pa" if p else "not recorded"))]
    if span_s is not None:
        rows.append(("lying still", _esc(f"{span_s[0]:.1f}–{span_s[1]:.1f} s ({_duration(span_s[1] - span_s[0])})")))
    return "<h2>Test conditions</h2>" + _kv_table(rows)


def _checks_section(ev: BoardEvaluation) -> str:
    parts = ["<h2>Against the datasheet</h2>"]
    if not ev.checks:
        return parts[0] + ("<p>No datasheet figures were given (<code>--part</code>, <code>--datasheet</code>), "
                           "so there is no verdict.</p>")
    tolerances = sorted({c.tolerance_pct for c in ev.checks})
    rule = ("every axis is at or below its limit" if tolerances == [0.0] else
            "every axis is at or below its limit + the tolerance")
    level = sorted({c.confidence for c in ev.checks})
    parts.append(f"<p>Tolerance used: <b>{_esc(', '.join(f'{t:g} %' for t in tolerances))}</b>. A figure passes "
                 f"when {rule}; the margin is the limit − the worst axis (|value|), negative when it is over. "
                 f"Where a figure has a confidence interval ({_esc(', '.join(f'{100 * v:g} %' for v in level))} "
                 "for all axes together), it passes only when the whole interval is at or below the limit, fails "
                 "when it is wholly above, and is <i>inconclusive (needs a longer record)</i> when it straddles "
                 "the limit; the last column says how long a record would decide it.</p>")
    parts.append('<table><tr><th class="k">figure (key)</th><th>limit</th><th>measured (x, y, z)'
                 '</th><th>worst</th><th>interval (worst axis)</th><th>margin</th><th>margin (% of limit)</th>'
                 '<th>tolerance</th><th>verdict</th><th class="k">source</th><th class="k">to decide it</th></tr>')
    for c in ev.checks:
        t = check_texts(c)
        measured = "<br>".join(_fmt(v) for v in c.measured)
        parts.append(f'<tr><td class="k">{_esc(figure_label(c.key))}<br><code>{_esc(c.key)}</code>'
                     f'</td><td>{t["limit"]}</td><td>{measured}</td><td>{t["worst"]}</td>'
                     f'<td>{_esc(t["interval"])}</td>'
                     f'<td>{t["margin"]}</td><td>{_esc(t["margin_pct"])}</td><td>{_esc(t["tolerance"])}</td>'
                     f'<td>{verdict_html(check_verdict(c))}</td><td class="k">{_esc(c.source)}: {_esc(c.note)}</td>'
                     f'<td class="k">{_esc(t["decided_by"] or "–")}</td></tr>')
    parts.append("</table>")
    return "".join(parts)


def _interval_note() -> str:
    from studio.analysis.noise import NoiseParams

    level = getattr(getattr(NoiseParams(), "confidence", None), "confidence", None)
    share = f"{100 * level:.0f} % " if isinstance(level, float) else ""
    return (f"<p class=\"na\">Below a figure: its {share}confidence interval (lo–hi) where the evaluation gives "
            "one; – where it could not be computed.</p>")


def _plots_section(ev: BoardEvaluation, arrays: SessionArrays) -> str:
    from studio.analysis import plots as p

    parts = ["<h2>Plots</h2>"]
    missing = [n for n in ev.notes if n.partition(":")[0] in SENSOR_NAMES]
    parts += [f"<p>No panels for the {_esc(SENSOR_NAMES[n.partition(':')[0]])}: {_esc(n.partition(':')[2].strip())}."
              "</p>" for n in missing]
    if not ev.sensors:
        return "".join(parts) + "<p>No sensor had enough readings to plot.</p>"
    figures = (("readings over time", lambda: p.series_png(ev, arrays)),
               ("noise spectra", lambda: p.psd_png(ev)),
               ("Allan deviation", lambda: p.allan_png(ev)),
               ("sample periods and clock offset", lambda: p.timing_png(ev, arrays)))
    for alt, draw in figures:
        try:
            parts.append(_img(draw(), alt))
        except p.PlotsUnavailable:
            raise
        except Exception as exc:  # one figure that cannot be drawn must not cost the filed page
            parts.append(f"<p>The {_esc(alt)} plot could not be drawn ({_esc(type(exc).__name__)}: "
                         f"{_esc(str(exc))}).</p>")
    return "".join(parts)


def render_html(ev: BoardEvaluation, arrays: SessionArrays, title: str = "Board evaluation",
                plots: bool = True, notes: tuple[str, ...] = (), provenance: Any = None, calibration: Any = None,
                span_s: tuple[float, float] | None = None, record_s: tuple[float, float] | None = None,
                generated_utc: str | None = None, unreliable: tuple[str, ...] = ()) -> str:
    """The report page.

    `plots=False` leaves out the figures (no matplotlib needed); `notes` are shown with the evaluation's
    own caveats. `provenance` (a `Provenance`) and `calibration` (a `CalibrationReview`) fill the session
    and calibration sections, which otherwise say they are unknown; `span_s` is the span evaluated and
    `record_s` the whole record's first and last board time, s from its first sample; `generated_utc`
    is stated as the date of the report; `unreliable` figure keys are flagged (a span too short for them).
    """
    out = ev.to_json()
    summary = session_summary(arrays)
    parts = [f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{_esc(title)}</title>"
             f"<style>{_STYLE}</style></head><body><h1>{_esc(title)}</h1>"]
    if generated_utc:
        parts.append(f"<p class=\"na\">Report generated {_esc(generated_utc)}.</p>")
    parts.append(_session_section(provenance, summary, span_s, record_s))
    parts.append(_conditions_section(arrays, span_s))
    parts.append(_notes_and_markers(provenance))
    parts.append(_calibration_section(calibration))
    parts.append(_checks_section(ev))

    parts.append("<h2>Noise</h2>")
    for name in ev.sensors:
        parts.append(_sensor_table(name, out[name], tuple(unreliable)))
    if any(k.endswith("_lo") for name in ev.sensors for k in out[name]):
        parts.append(_interval_note())
    parts.append(_allan_section(ev))
    notes = list(notes) + [n for name in ev.sensors for n in out[name]["notes"]] + list(out["timing"]["notes"])

    parts.append("<h2>Timing</h2><table>")
    for key, label, scale in TIMING_LABELS:
        parts.append(f'<tr><td class="k">{_esc(label)}</td><td>{_fmt(out["timing"].get(key), scale)}</td></tr>')
    parts.append("</table>")
    if ev.sensor_timing:
        parts.append("<table><tr><th class=\"k\">sensor</th><th>rate (Hz)</th><th>jitter (µs)</th><th>gaps</th></tr>")
        for name, st in ev.sensor_timing.items():
            parts.append(f'<tr><td class="k">{_esc(SENSOR_NAMES.get(name, name))}</td><td>{_fmt(st.rate_hz)}</td>'
                         f'<td>{_fmt(st.period_std_s, 1e6)}</td><td>{st.gaps}</td></tr>')
        parts.append("</table>")
    if notes:
        parts.append("<h2>Caveats</h2><ul class=\"notes\">" + "".join(f"<li>{_esc(n)}</li>" for n in notes)
                     + "</ul>")

    if plots:
        parts.append(_plots_section(ev, arrays))
    parts.append("<p class=\"na\">Noise density: one-sided Welch PSD (Hann window, half-overlapping segments of "
                 "10 s or 2/9 of the record, whichever is shorter, so that at least 8 are averaged) over the band "
                 "where the noise is white (1/(2τ) of the Allan curve's −1/2 range, capped at 80 % of Nyquist; "
                 "10–80 % of Nyquist when there is none). Random walk: the −1/2-slope Allan line at τ = 1 s; bias instability: Allan minimum / "
                 "0.664 (IEEE Std 952). See docs/board-evaluation.md.</p></body></html>")
    return "".join(parts)
