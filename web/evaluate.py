"""Board evaluation in the page: noise figures and Allan deviation of the still board, and live timing health.

The analysis runs on the pipeline's raw history (`Pipeline.history()`, the last few minutes) when
the user asks for it, on its longest still span only (`studio.analysis.span`, as `studio noise` does),
and says which span that was; the timing histogram refreshes with the panel from the same history.
"""

from __future__ import annotations

import html
import time

import numpy as np
import viser.uplot

from studio.analysis.datasheets import part_figures
from studio.analysis.span import SpanEvaluation, evaluate_still_span
from studio.analysis.timing import timing_health
from studio.pipeline import Pipeline
from web.charts import _series

_XYZ = ("#e03131", "#2f9e44", "#1971c2")
TIMING_SAMPLES = 3000
"""Samples the live timing figures cover (15-30 s at 100-200 Hz)."""
TIMING_REFRESH_S = 1.0
DEFAULT_PARTS = ("fxos8700", "fxas21002")
"""The bundled datasheets the page compares with (the NXP reference board's parts)."""


def figures_html(ev) -> str:
    """A compact table of the figures that judge a board, with the datasheet checks' pass/fail."""
    rows = []
    fmt = {"accel": ("noise_density_ug_rthz", "µg/√Hz"), "gyro": ("noise_density_mdps_rthz", "mdps/√Hz"),
           "mag": ("noise_density_nt_rthz", "nT/√Hz")}
    figures = ev.figures_json()
    for sensor, (key, unit) in fmt.items():
        if sensor in figures:
            values = ", ".join("–" if v is None else f"{v:.1f}" for v in figures[sensor][key])
            rows.append(f"<tr><td>{sensor} noise</td><td>{values} {unit}</td></tr>")
    if "gyro" in figures:
        arw = ", ".join("–" if v is None else f"{v:.3f}" for v in figures["gyro"]["arw_deg_rthr"])
        bi = ", ".join("–" if v is None else f"{v:.1f}" for v in figures["gyro"]["bias_instability_dph"])
        rows.append(f"<tr><td>gyro ARW</td><td>{arw} °/√h</td></tr><tr><td>gyro bias inst.</td><td>{bi} °/h</td></tr>")
    def describe(c) -> str:
        measured = ", ".join("–" if m is None else f"{m:.3g}" for m in c.measured)
        verdict = {"pass": "pass", "fail": "FAIL", "inconclusive": "inconclusive (needs a longer record)",
                   None: "not measured"}[c.verdict]
        return f"{c.key}: {measured} vs {c.limit:.3g} ({c.source}) {verdict}"

    colour = {"pass": "#2b8a3e", "fail": "#c92a2a", "inconclusive": "#8a5a00"}
    checks = "".join(
        f"<li style='color:{colour[c.verdict]}'>{html.escape(describe(c))}</li>"
        for c in ev.checks if c.verdict is not None)
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in ev.notes)
    return (f"<table style='font-size:12px;width:100%'>{''.join(rows)}</table>"
            + (f"<ul style='margin:2px 0 0 14px;padding:0;font-size:12px'>{checks}</ul>" if checks else "")
            + (f"<ul style='margin:2px 0 0 14px;padding:0;font-size:11px;color:#868e96'>{notes}</ul>" if notes else ""))


def evaluation_html(result: SpanEvaluation) -> str:
    """Which span was evaluated (or why nothing was) and its caveats, above the figures."""
    if result.evaluation is None:
        why = result.error or "nothing to evaluate"
        return (f"<p style='font-size:12px;color:#c92a2a;margin:0'>Not evaluated: {html.escape(why)}. "
                "Let the board lie still and press again.</p>")
    head, *rest = result.notes or ("",)
    caveats = "".join(f"<li>{html.escape(n)}</li>" for n in rest)
    return ((f"<p style='font-size:12px;margin:0 0 2px 0'>{html.escape(head)}</p>" if head else "")
            + (f"<ul style='margin:0 0 2px 14px;padding:0;font-size:11px;color:#8a5a00'>{caveats}</ul>"
               if caveats else "")
            + figures_html(result.evaluation))


def _band_series(colours: tuple[str, ...]) -> tuple:
    """The 68 % bounds (lower, upper per axis) as faint lines; the bands fill between them."""
    return tuple(viser.uplot.Series(label=f"{axis} {edge} 68 %", stroke=f"{colour}55", width=0.5)
                 for axis, colour in zip("xyz", colours) for edge in ("lo", "hi"))


class EvaluateTab:
    """The Evaluate tab of one browser tab's control panel (built inside it: web.panel.Panel.tab)."""

    def __init__(self, gui, pipeline: Pipeline, live_timing: "LiveTiming | None" = None) -> None:
        self.pipeline = pipeline
        self.live_timing = live_timing or LiveTiming(pipeline)
        """Where the timing figures come from (the app lends every tab one, so they are computed once)."""
        run = gui.add_button("Analyse noise (keep the board still)")
        self.figures = gui.add_html("<i>Collects up to 5 minutes of raw data; press to analyse it.</i>")
        self.allan = gui.add_uplot(
            data=(np.array([0.1, 1.0]), *(np.ones(2) for _ in range(9))),
            series=_series(("gyro x", "gyro y", "gyro z"), _XYZ) + _band_series(_XYZ),
            bands=tuple(viser.uplot.Band(series=(4 + 2 * i + 1, 4 + 2 * i), fill=f"{c}33")
                        for i, c in enumerate(_XYZ)),
            scales={"x": viser.uplot.Scale(time=False, distr=3), "y": viser.uplot.Scale(distr=3)},
            legend=viser.uplot.Legend(show=True), aspect=1.6,
            title="Gyro Allan deviation [°/s] vs τ [s], 68 % band")
        self.timing = gui.add_markdown("")
        self.histogram = gui.add_uplot(
            data=(np.zeros(2), np.zeros(2)), series=_series(("periods",), ("#1971c2",)),
            scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
            legend=viser.uplot.Legend(show=False), aspect=2.5, title="Sample periods [ms]")
        run.on_click(lambda _e: self.analyse())
        self._last_refresh_s = 0.0

    def analyse(self) -> None:
        arrays = self.pipeline.history()
        if len(arrays) < 100:
            self.figures.content = "<i>not enough data yet: let the board stream for a while</i>"
            return
        figures, _notes, _errors = part_figures(DEFAULT_PARTS)
        result = evaluate_still_span(arrays, datasheet=figures)
        self.figures.content = evaluation_html(result)
        if result.evaluation is None:
            return
        gyro = result.evaluation.sensors.get("gyro")
        if gyro is not None and len(gyro.axes[0].taus_s) >= 2:
            taus = gyro.axes[0].taus_s
            n = len(taus)
            bounds = [np.asarray(b[:n]) for a in gyro.axes for b in (a.adev_lo, a.adev_hi)]
            self.allan.data = (taus, *(np.asarray(a.adev[:n]) for a in gyro.axes), *bounds)

    def refresh(self) -> None:
        now = time.monotonic()
        if now - self._last_refresh_s < TIMING_REFRESH_S:
            return
        self._last_refresh_s = now
        shown = self.live_timing.latest(now)
        if shown is None:
            return
        self.timing.content, histogram = shown
        if histogram is not None:
            self.histogram.data = histogram


class LiveTiming:
    """The live timing figures (text, histogram) of one pipeline, computed once per TIMING_REFRESH_S for every
    tab: each costs ~7 ms (a copy of the last TIMING_SAMPLES samples, then the timing analysis), and ten
    control tabs each computing their own took ~7 % of a core."""

    def __init__(self, pipeline: Pipeline) -> None:
        self.pipeline = pipeline
        self._computed_s = -float("inf")
        self._shown: tuple[str, tuple | None] | None = None

    def latest(self, now_s: float) -> tuple[str, tuple | None] | None:
        """The timing line (markdown) and the histogram's data (None: too few periods), at most TIMING_REFRESH_S
        old at `now_s` (time.monotonic()); None while fewer than ten samples have a time."""
        if now_s - self._computed_s >= TIMING_REFRESH_S:
            self._computed_s = now_s
            self._shown = self._compute()
        return self._shown

    def _compute(self) -> tuple[str, tuple | None] | None:
        arrays = self.pipeline.history(last=TIMING_SAMPLES)
        if np.isfinite(arrays.t_s).sum() < 10:
            return None
        th = timing_health(arrays.t_s, arrays.seq, arrays.host_t_s)
        std = th.period_std_s * 1e3 if th.period_std_s is not None else float("nan")
        drift = "–" if th.drift_ppm is None else f"{th.drift_ppm:+.0f} ppm"
        text = (f"rate **{(th.rate_hz or 0):.2f} Hz** · jitter {std:.3f} ms · max "
                f"{(th.period_max_s or 0) * 1e3:.1f} ms · gaps {th.gaps} · dropped "
                f"{th.dropped_seq if th.dropped_seq is not None else '–'} · clock drift {drift}")
        edges, counts = np.asarray(th.histogram.edges_s), np.asarray(th.histogram.counts, dtype=float)
        return text, ((edges[:-1] + edges[1:]) / 2 * 1e3, counts) if len(counts) >= 2 else None
