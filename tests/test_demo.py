"""The demo's parts without a browser: the heading dial's needle, the QR code (read back by zxing-cpp), the
hotkey line, `studio run --model` and `--dial`."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import segno

from web.dial import DIAL_PX, heading_dial_svg, needle_tip
from web.share import QR_QUIET_ZONE_MODULES, qr_svg, share_html


def _needle(svg: str) -> tuple[float, float, float]:
    m = re.search(r"<line data-needle='([\d.]+)' x1='[\d.]+' y1='[\d.]+' x2='([\d.-]+)' y2='([\d.-]+)'", svg)
    assert m, svg
    return float(m.group(1)), float(m.group(2)), float(m.group(3))


@pytest.mark.parametrize("compass_deg, direction", [(0.0, (0, -1)), (90.0, (1, 0)), (180.0, (0, 1)),
                                                     (270.0, (-1, 0)), (-90.0, (-1, 0)), (450.0, (1, 0))])
def test_the_needle_points_to_the_heading_clockwise_from_north_up(compass_deg, direction):
    """Screen y grows downwards: north is up, east to the right (a derivation, not the code's formula)."""
    shown_deg, x, y = _needle(heading_dial_svg(compass_deg))
    c = DIAL_PX / 2
    length = math.hypot(x - c, y - c)
    assert length > 0.6 * c
    assert (x - c) / length == pytest.approx(direction[0], abs=1e-3)
    assert (y - c) / length == pytest.approx(direction[1], abs=1e-3)
    assert shown_deg == pytest.approx(compass_deg % 360.0, abs=0.05)


def test_a_heading_in_between_lies_between_its_neighbours():
    c, r = 100.0, 50.0
    x, y = needle_tip(45.0, c, r)  # north-east: right of and above the centre, equally
    assert x - c == pytest.approx(c - y) == pytest.approx(r / math.sqrt(2))


@pytest.mark.parametrize("value", [None, math.nan, math.inf])
def test_no_heading_draws_the_card_without_a_needle(value):
    svg = heading_dial_svg(value)
    assert "data-needle" not in svg and "no heading" in svg
    assert not re.search(r"\b(nan|inf)\b", svg, re.IGNORECASE)


def _read_qr(svg_matrix_url: str) -> list[str]:
    """The code as pixels (from the encoder's module matrix, with its quiet zone), read by zxing-cpp."""
    import zxingcpp

    code = segno.make(svg_matrix_url, error="m", micro=False)
    modules = np.array([[1 if m else 0 for m in row] for row in code.matrix_iter(border=QR_QUIET_ZONE_MODULES)],
                       dtype=np.uint8)
    image = np.kron(255 * (1 - modules), np.ones((6, 6), dtype=np.uint8)).astype(np.uint8)
    return [r.text for r in zxingcpp.read_barcodes(image)]


def test_the_viewer_link_round_trips_through_an_independent_qr_reader():
    url = "http://192.0.2.7:8080/?token=Zm9vYmFyYmF6cXV4cXV1eA"
    assert _read_qr(url) == [url]
    svg = qr_svg(url)
    assert svg.startswith("<svg") and "token" not in svg  # the link is drawn as modules, not text


def test_the_share_panel_escapes_the_link_and_says_why_when_there_is_none():
    hostile = "http://x/?token=<script>alert(1)</script>"
    html = share_html(hostile, "0.0.0.0")
    assert "<script>" not in html and "&lt;script&gt;" in html
    none = share_html(None, "127.0.0.1")
    assert "data-qr" not in none and "--host 0.0.0.0" in none and "127.0.0.1" in none


def test_the_demo_readout_names_its_keys():
    from web.tab_view import demo_key_hint

    hint = demo_key_hint(("H", "D", "Q"))
    assert "H: controls" in hint and "D: heading dial" in hint and "Q: viewer link QR code" in hint
    assert "H:" not in demo_key_hint(("D", "Q"))  # a viewer's demo has no controls to bring back


def test_run_refuses_a_model_it_cannot_use(tmp_path, capsys):
    from studio.cli import main

    bad = tmp_path / "board.step"
    bad.write_bytes(b"ISO-10303-21;")
    assert main(["run", "--no-browser", "--port", "0", "--model", str(bad)]) != 0
    assert "cannot use the model" in capsys.readouterr().err
    assert main(["run", "--no-browser", "--port", "0", "--model", str(tmp_path / "missing.glb")]) != 0
    assert "missing.glb" in capsys.readouterr().err


def test_run_takes_a_model_and_the_dial_for_the_demo(tmp_path, monkeypatch):
    """`--model` reaches the app parsed (the same loader as the page's upload); `--dial` opens the dial."""
    import web.app
    from studio.cli import main

    made = {}

    class Stub(Exception):
        pass

    def capture(pipeline, **kwargs):
        made.update(kwargs)
        raise Stub

    monkeypatch.setattr(web.app, "StudioApp", capture)
    monkeypatch.setattr("signal.signal", lambda *_a: None)  # the command's Ctrl-C handler is not for pytest
    obj = tmp_path / "case.obj"
    obj.write_text("o case\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    # the stub stops the command where the app would be made (the CLI reports it as a failure)
    assert main(["run", "--no-browser", "--port", "0", "--demo", "--dial", "--model", str(obj)]) != 0
    assert made["demo"] and made["dial"]
    assert [p.name for p in made["model"]] == ["case"]
