"""NXP V7 on the page, in Chromium: the algorithm choice and Compare with list NXP's algorithms as on the board, and Q9 drives the pose."""

from __future__ import annotations

import pytest

from studio.fusion import NXP_ALGORITHMS
from studio.fusion.frames import enu_quat_from_frame
from studio.rotations import quat_angle_between_deg
from tests.browser import board_quat, dismiss_notifications, open_studio, open_tab
from tests.studio_harness import InProcessStudio
from tests.waiting import wait_until

pytestmark = pytest.mark.browser

NXP_LABELS = [f"{code} · NXP V7 (as on the board)" for code in NXP_ALGORITHMS]


@pytest.fixture
def studio(port, tmp_path):
    s = InProcessStudio(port, tmp_path, url="sim://?seed=11&speed=0.3")  # a slow tumble: the pose lags little
    yield s
    s.close()


def test_nxp_v7_is_offered_beside_the_studios_and_q9_moves_the_pose(studio, page, artifacts):
    page.set_viewport_size({"width": 1280, "height": 900})
    open_studio(page, studio.app.url)
    dismiss_notifications(page)
    assert wait_until(lambda: len(studio.app.tabs) == 1, 60)
    panel = studio.app.tabs[0].panel
    open_tab(page, "Fusion")  # a real press, retried: a locator click on a tab is what failed in issue 28

    # Compare with: the three groups labelled, NXP's algorithms among the boxes; a ticked one joins the table
    page.get_by_text("Compare with", exact=True).click()
    for heading in ("NXP V7 (as on the board)", "the studio's", "references", "the board's own"):
        page.get_by_text(heading, exact=True).wait_for(timeout=90000)
    assert set(NXP_ALGORITHMS) <= set(panel.fusion.compare)
    page.locator(f"[id='{panel.fusion.compare['Q9']._impl.uuid}']").click()
    assert wait_until(lambda: panel.fusion.compare["Q9"].value, 60)
    page.wait_for_function("() => [...document.querySelectorAll('table.compare-table tr')].some("
                           "r => r.innerText.trim().startsWith('Q9'))", timeout=60000)
    page.get_by_text("Compare with", exact=True).click()

    # the algorithm choice: NXP's six, labelled, beside the studio's and the references
    page.locator(f"[id='{panel.fusion.algorithm._impl.uuid}']").click()
    page.get_by_role("option", name=NXP_LABELS[-1], exact=True).wait_for(timeout=90000)
    options = page.get_by_role("option").all_inner_texts()
    assert all(label in options for label in NXP_LABELS), options
    assert "tilt" in options and "kalman9" in options and "vqf · reference" in options and "board" in options
    page.get_by_role("option", name="Q9 · NXP V7 (as on the board)", exact=True).click()
    assert wait_until(lambda: studio.pipeline.snapshot().algorithm == "Q9", 60)
    page.wait_for_timeout(1500)  # the pose view takes the new choice on its next refresh

    # the solid board now follows NXP's Q9, not the studio's kalman9 (they differ on an uncalibrated tumble)
    nearer_q9, seen = 0, []
    for _ in range(8):
        shown = board_quat(page)
        snap = studio.pipeline.snapshot()
        q9, k9 = snap.orientations["Q9"], snap.orientations["kalman9"]
        to_q9 = quat_angle_between_deg(shown, enu_quat_from_frame(q9.frame, q9.quat_wxyz))
        to_k9 = quat_angle_between_deg(shown, enu_quat_from_frame(k9.frame, k9.quat_wxyz))
        nearer_q9 += to_q9 < to_k9
        seen.append(tuple(shown))
        page.wait_for_timeout(400)
    assert nearer_q9 >= 6, (nearer_q9, seen)
    assert len(set(seen)) > 1  # and it moves
    page.wait_for_function("() => document.body.innerText.includes('roll ')", timeout=90000)
    page.screenshot(path=str(artifacts / "nxp_v7_q9.png"))
