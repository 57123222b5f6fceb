"""The filed pages in a real browser: the single-board report and the lot report lay out within the window,
show their plots, and say which still span they evaluated (headless Chromium; screenshots for docs/img)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from studio.cli import main
from studio.samples import Sample
from studio.simulator import BoardParams, SensorModelParams, SimBoard
from studio.sources import write_csv_samples

pytestmark = pytest.mark.browser

RATE_HZ = 100.0
FITS_JS = "() => document.documentElement.scrollWidth <= window.innerWidth + 1"
IMAGES_JS = "() => Array.from(document.images).map(i => i.complete && i.naturalWidth > 0)"


def _picked_up_csv(path: Path, seconds: float = 150.0, move_s: tuple[float, float] = (135.0, 150.0)) -> Path:
    """A board lying flat for `seconds` (white noise), then picked up and turned during `move_s`."""
    rng = np.random.default_rng(7)
    t = np.arange(int(seconds * RATE_HZ)) / RATE_HZ
    gyro = rng.normal(0.0, 0.05, (len(t), 3)) + [0.2, -0.1, 0.05]
    accel = rng.normal(0.0, 0.0008, (len(t), 3)) + [0.0, 0.0, 1.0]
    inside = (t >= move_s[0]) & (t < move_s[1])
    phase = 2 * np.pi * (t[inside] - move_s[0]) / (move_s[1] - move_s[0])
    gyro[inside] += 90.0 * np.column_stack([np.sin(phase), np.sin(2 * phase), 0.4 * np.sin(phase)])
    accel[inside] += 0.3 * np.column_stack([np.sin(phase), np.cos(phase) - 1.0, 0.1 * np.sin(3 * phase)])
    samples = [Sample(t_s=float(ti), accel_g=tuple(a), gyro_dps=tuple(g)) for ti, a, g in zip(t, accel, gyro)]
    with open(path, "w", newline="") as f:
        write_csv_samples(samples, f)
    return path


def _still_csv(path: Path, density_mdps: float, seed: int, seconds: float = 30.0) -> Path:
    board = SimBoard(BoardParams(profile="still", seed=seed, rate_hz=RATE_HZ, name=path.stem,
                                 sensors=SensorModelParams(gyro_noise_mdps_rthz=density_mdps)))
    samples = [Sample(t_s=r.t_us * 1e-6, accel_g=r.accel_g, gyro_dps=r.gyro_dps, mag_ut=r.mag_ut)
               for r in board.readings(board.duration_samples(seconds))]
    with open(path, "w", newline="") as f:
        write_csv_samples(samples, f)
    return path


def _open(page, path: Path, width: int = 1280, height: int = 900) -> str:
    page.set_viewport_size({"width": width, "height": height})
    page.goto(path.resolve().as_uri())
    page.wait_for_load_state("load")
    return page.inner_text("body")


def test_the_report_fits_the_window_shows_its_plots_and_names_the_span(page, tmp_path, artifacts, capsys):
    csv = _picked_up_csv(tmp_path / "picked_up.csv")
    out = tmp_path / "report.html"
    assert main(["report", str(csv), "-o", str(out), "--part", "fxas21002"]) == 0
    capsys.readouterr()
    text = _open(page, out)
    assert "the board moved at" in text and "evaluated the still span" in text
    assert "tolerance" in text.lower() and "0 %" in text
    assert page.evaluate(FITS_JS), "the report is wider than a 1280 px window"
    images = page.evaluate(IMAGES_JS)
    assert len(images) == 4 and all(images), images
    page.screenshot(path=str(artifacts / "report_top.png"))
    allan = page.locator('img[alt="Allan deviation"]')
    allan.scroll_into_view_if_needed()
    allan.screenshot(path=str(artifacts / "report_allan.png"))


def test_the_lot_report_fits_the_window_and_lists_every_unit(page, tmp_path, artifacts, capsys):
    folder = tmp_path / "lot"
    folder.mkdir()
    for seed, density in enumerate((12.0, 20.0, 28.0, 40.0)):
        _still_csv(folder / f"unit-{seed + 1}.csv", density, seed)
    (folder / "unit-9.sfr").write_bytes(b"not a recording at all")
    out = tmp_path / "lot.html"
    assert main(["report", str(folder), "-o", str(out), "--jobs", "1",
                 "--datasheet", "gyro.noise_density_mdps_rthz=25"]) == 0
    capsys.readouterr()
    text = _open(page, out)
    for unit in ("unit-1", "unit-2", "unit-3", "unit-4", "unit-9"):
        assert unit in text, unit
    assert page.evaluate(FITS_JS), "the lot report is wider than a 1280 px window"
    page.screenshot(path=str(artifacts / "lot_report.png"), full_page=True)


A4_CONTENT_PX = round((210 - 2 * 12) / 25.4 * 96)
"""The width of an A4 page inside the lot report's 12 mm print margins, CSS px (96 per inch)."""
OVERFLOW_JS = """(limit) => {
  const cut = [];
  for (const el of document.querySelectorAll('table, th, td')) {
    const r = el.getBoundingClientRect();
    if (r.right > limit + 1) cut.push(el.tagName + ': ' + el.innerText.slice(0, 40));
  }
  for (const w of document.querySelectorAll('.wide')) if (w.scrollWidth > w.clientWidth + 1) cut.push('scrolls');
  return cut;
}"""


def test_the_lot_report_prints_to_a4_without_losing_columns(page, tmp_path, capsys):
    import re

    folder = tmp_path / "lot"
    folder.mkdir()
    for seed, density in enumerate((12.0, 20.0, 28.0)):
        _still_csv(folder / f"unit-with-a-long-serial-number-{seed + 1}.csv", density, seed, seconds=20.0)
    limits = ["gyro.noise_density_mdps_rthz=25", "gyro.arw_deg_rthr=1", "gyro.bias_instability_dph=50",
              "gyro.std_dps=0.5", "gyro.mean_dps=3", "accel.noise_density_ug_rthz=126", "accel.std_g=0.01",
              "mag.noise_density_nt_rthz=100", "mag.std_ut=2"]
    out = tmp_path / "lot.html"
    assert main(["report", str(folder), "-o", str(out), "--jobs", "1",
                 *[a for lim in limits for a in ("--datasheet", lim)]]) == 0
    capsys.readouterr()
    page.goto(out.resolve().as_uri())
    page.wait_for_load_state("load")
    page.emulate_media(media="print")
    page.set_viewport_size({"width": A4_CONTENT_PX, "height": 1000})
    assert page.evaluate(OVERFLOW_JS, A4_CONTENT_PX) == []
    text = page.inner_text("body")
    headers = page.evaluate("() => [...document.querySelectorAll('table.units th')].map(t => t.innerText)")
    assert len([h for h in headers if "≤" in h]) == len(limits)  # a verdict column per limit, none lost
    assert all(h.split("\n")[0] in text for h in headers)
    pdf = page.pdf(format="A4", prefer_css_page_size=True)
    boxes = re.findall(rb"/MediaBox\s*\[\s*0 0 ([\d.]+) ([\d.]+)\s*\]", pdf)
    pages = len(re.findall(rb"/Type\s*/Page\b", pdf))
    assert boxes and pages >= 1
    assert all(abs(float(w) - 595.28) < 1.0 and abs(float(h) - 841.89) < 1.0 for w, h in boxes)  # A4 portrait
