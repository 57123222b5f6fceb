"""A damaged recording replayed in a real page says so (issue 30, item 6): the notice and the errors of the link."""

from __future__ import annotations

import re

import pytest

from tests.browser import open_studio, open_tab
from tests.studio_harness import InProcessStudio
from tests.test_export_csv import make_recording
from tests.test_faults_cli import damage
from tests.waiting import wait_until

pytestmark = pytest.mark.browser


def test_the_page_of_a_damaged_replay_shows_the_damage(port, tmp_path, page):
    from studio.recording import iter_records

    clean = make_recording(tmp_path / "clean.sfr", reads=300, read_bytes=256)
    damaged = tmp_path / "damaged.sfr"
    damaged.write_bytes(damage(clean.read_bytes(), seed=15))
    report: list = []
    for _ in iter_records(damaged, report):
        pass
    stretches = report[0].damaged_records
    assert stretches > 0
    # wait=page, as `studio replay` has it: the page that connects is the one that must hear of the damage
    s = InProcessStudio(port, tmp_path, url=f"replay://{damaged}?speed=0.5&hold=1&wait=page")
    try:
        open_studio(page, s.app.url)
        page.wait_for_function("(t) => document.body.innerText.includes(t)",
                               arg=f"This recording is damaged: {stretches} damaged stretches", timeout=90000)
        assert wait_until(lambda: s.pipeline.snapshot().errors_total >= stretches, 60)
        open_tab(page, "Device")
        page.wait_for_function("() => /errors [1-9]/.test(document.body.innerText)", timeout=90000)
        shown = int(re.search(r"errors (\d+)", page.inner_text("body")).group(1))
        assert shown >= stretches
    finally:
        s.close()
