"""The terminal summary of `studio noise`: the report's labels with units, the intervals, and the verdict lines."""

from __future__ import annotations

from studio.analysis.evaluation import clean_json


def _aligned(rows: list[list[str]], left: tuple[int, ...] = (0,)) -> list[str]:
    """Rows of cells as lines, two spaces apart: the `left` columns left-aligned (text), the rest
    right-aligned (numbers)."""
    widths = [max(len(r[i]) for r in rows if i < len(r)) for i in range(max(len(r) for r in rows))]
    return ["  " + "  ".join(c.ljust(widths[i]) if i in left else c.rjust(widths[i]) for i, c in enumerate(r)).rstrip()
            for r in rows]


def summary_lines(ev, notes: list[str]) -> list[str]:
    """The lines of the summary of a `BoardEvaluation` and the notes said before its own."""
    from studio.analysis.noise import AXES
    from studio.analysis.report import FIELD_LABELS, SENSOR_NAMES, TIMING_LABELS, _fmt, check_texts, figure_cells
    from studio.analysis.report import figure_label

    lines: list[str] = []
    out = clean_json(ev.to_json())
    for name in ev.sensors:
        obj = out[name]
        vector = any(isinstance(obj.get(k), list) for k in FIELD_LABELS)
        lines.append(f"{SENSOR_NAMES.get(name, name)}  ({obj['samples']} samples at {_fmt(obj['rate_hz'])} Hz)")
        rows = [["figure", *(AXES if vector else ("value",))]]
        for key, label in FIELD_LABELS.items():
            if key not in obj:
                continue
            cells = [value + ("" if interval is None else f" ({interval})")
                     for value, interval in figure_cells(obj, key, vector)]
            rows.append([label, *cells])
        lines += _aligned(rows)
    if any(k.endswith("_lo") for name in ev.sensors for k in out[name]):
        lines.append("  (in brackets: the figure's confidence interval, lo–hi)")
    t = out["timing"]
    lines.append("timing")
    lines += _aligned([[label, _fmt(t.get(key), scale)] for key, label, scale in TIMING_LABELS])
    if ev.checks:
        tolerances = ", ".join(sorted({f"{c.tolerance_pct:g} %" for c in ev.checks}))
        lines.append(f"datasheet (tolerance {tolerances}; margin = limit − worst axis, negative when over)")
        rows = []
        for c in ev.checks:
            x = check_texts(c)
            rows.append([x["verdict"], f"{figure_label(c.key)} [{c.key}]", f"limit {x['limit']}",
                         f"measured {x['measured']}", f"margin {x['margin']} ({x['margin_pct']})",
                         f"tolerance {x['tolerance']}", c.source])
            if x["decided_by"]:
                rows.append(["", f"  interval {x['interval']}: {x['decided_by']}"])
        lines += _aligned(rows, left=(0, 1, 2, 3, 4, 5, 6))
    lines += [f"note: {n}" for n in notes + [n for name in ev.sensors for n in out[name]["notes"]] + t["notes"]]
    return lines
