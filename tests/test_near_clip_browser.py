"""What the page draws per frame, in Chromium: the camera's near plane past viser's background plane from the
studio's camera and never in front of anything drawn, wherever the camera goes; every second raw magnetometer
reading on the sphere."""

from __future__ import annotations

import math

import pytest

from tests.browser import open_studio
from tests.studio_harness import InProcessStudio
from tests.waiting import wait_until
from web.tab_view import STUDIO_CAMERA_M, STUDIO_LOOK_AT_M
from web.magsphere import ORIGIN
from web.near_clip import BACKGROUND_PLANE_M, CLIPPED_NEAR_M, VISER_NEAR_M

pytestmark = pytest.mark.browser

CLEARANCES_JS = """() => {
  // How far each drawn object's bounding box is from the camera, from the page's own geometry.
  const m = window.__viserMutable, cam = m.camera, out = [];
  m.scene.updateMatrixWorld(true);
  m.scene.traverseVisible(o => {
    if (!o.geometry || !o.geometry.attributes.position || o.material === m.backgroundMaterial) return;
    let b;
    if (o.isInstancedMesh) { o.computeBoundingBox(); b = o.boundingBox.clone(); }
    else { o.geometry.computeBoundingBox(); b = o.geometry.boundingBox.clone(); }
    if (b.isEmpty()) return;
    if (o.material.uniforms && o.material.uniforms.cellSize) {  // viser's grid shader lays its plane's y along z
      [b.min.y, b.min.z, b.max.y, b.max.z] = [b.min.z, b.min.y, b.max.z, b.max.y];
    }
    b.applyMatrix4(o.matrixWorld);
    let name = '', p = o;
    while (p && !name) { name = p.name; p = p.parent; }
    out.push([o.type + ' ' + name, b.distanceToPoint(cam.position)]);
  });
  return { near: cam.near, at: cam.position.toArray(), objects: out };
}"""

RAW_POINTS_JS = """() => { let n = null;
  window.__viserMutable.nodeRefFromName['/mag/raw'].traverse(o => {
    if (o.isPoints) n = o.geometry.attributes.position.count; });
  return n; }"""

CLOSE_CAMERAS_M = [
    ((0.0, -1.2, 0.6), (0.0, 0.0, 0.0)),  # close to the board
    ((ORIGIN[0], ORIGIN[1] - 1.5, ORIGIN[2] + 0.3), ORIGIN),  # close to the magnetometer sphere
    ((0.0, -2.9, 0.0), (0.0, 0.0, -0.5)),  # low over the grid's south edge and its "S"
]
"""Where a user might take the camera: each within a metre or so of something drawn."""


@pytest.fixture
def studio(port, tmp_path):
    s = InProcessStudio(port, tmp_path, url="sim://?seed=11&rate=200")  # its 2000 raw readings in 10 s
    yield s
    s.close()


def test_the_near_plane_clips_the_background_plane_and_nothing_drawn_and_the_raw_stream_is_thinned(studio, page):
    open_studio(page, studio.app.url)
    page.wait_for_function(f"() => window.__viserMutable.camera.near === {CLIPPED_NEAR_M}", timeout=90000)
    seen = page.evaluate(CLEARANCES_JS)
    assert seen["near"] > BACKGROUND_PLANE_M  # viser's plane, 1 m ahead, is clipped away
    assert len(seen["objects"]) >= 5, seen  # the board's parts, the grid, the sphere's points, the axes
    assert min(d for _, d in seen["objects"]) > seen["near"], seen
    assert wait_until(lambda: len(studio.app.tabs) == 1, 60)
    client = studio.app.tabs[0].client
    for position, look_at in CLOSE_CAMERAS_M:  # as a user's orbit or zoom would
        client.camera.position, client.camera.look_at = position, look_at
        assert wait_until(lambda: math.dist(client.camera.position, position) < 0.01, 90)  # the page moved
        page.wait_for_function(f"() => window.__viserMutable.camera.near === {VISER_NEAR_M}", timeout=90000)
        seen = page.evaluate(CLEARANCES_JS)
        close = min(d for _, d in seen["objects"])
        assert close < CLIPPED_NEAR_M, seen  # something is near enough that the far near plane would cut it ...
        assert close > seen["near"], seen  # ... and the near plane in use cuts nothing
    client.camera.position, client.camera.look_at = STUDIO_CAMERA_M, STUDIO_LOOK_AT_M  # back: clipped again
    page.wait_for_function(f"() => window.__viserMutable.camera.near === {CLIPPED_NEAR_M}", timeout=90000)
    assert wait_until(lambda: len(studio.pipeline.snapshot().mag_raw_ut) == 2000, 90)  # the stream's window is full
    page.wait_for_function(f"() => ({RAW_POINTS_JS})() === 1000", timeout=90000)  # every second reading drawn
