"""Board models: the bundled PCB, and user GLB/OBJ/STL files validated before they reach the scene."""

import struct

import numpy as np
import pytest

from web.models import BOARD_EXTENT, MAX_MODEL_BYTES, ModelError, board_parts, load_user_model, parse_obj, parse_stl

CUBE_OBJ = """# a unit cube
o box
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 0 1
v 1 0 1
v 1 1 1
v 0 1 1
f 1 2 3 4
f 5 6 7 8
f 1 2 6 5
f 2/1/1 3/2/2 7/3/3 6/4/4
f -8 -5 -1 -4
"""


def _binary_stl(triangles):
    data = bytearray(80) + struct.pack("<I", len(triangles))
    for tri in triangles:
        data += struct.pack("<3f", 0, 0, 1) + b"".join(struct.pack("<3f", *v) for v in tri) + b"\0\0"
    return bytes(data)


def test_the_bundled_board_has_a_pcb_a_chip_and_a_connector_in_board_axes():
    parts = {p.name: p for p in board_parts()}
    assert {"pcb", "chip", "connector", "pin1"} <= set(parts)
    pcb = parts["pcb"].vertices
    assert np.ptp(pcb[:, 1]) > np.ptp(pcb[:, 0]) > np.ptp(pcb[:, 2])  # long along y, thin along z
    assert parts["chip"].vertices[:, 2].min() >= pcb[:, 2].max() - 1e-6  # the chip sits on the top side (+z)
    assert parts["chip"].vertices[:, 1].mean() > 0 > parts["connector"].vertices[:, 1].mean()


def test_obj_polygons_are_fanned_and_negative_indices_resolved():
    [part] = parse_obj(CUBE_OBJ)
    assert part.faces.shape == (10, 3) and part.vertices.shape == (8, 3)


def test_user_models_are_scaled_to_the_board_size():
    parts = load_user_model("cube.obj", CUBE_OBJ.encode())
    extent = np.ptp(np.concatenate([p.vertices for p in parts]), axis=0).max()
    assert extent == pytest.approx(BOARD_EXTENT)


def test_binary_and_ascii_stl_are_read():
    tri = [((0, 0, 0), (1, 0, 0), (0, 1, 0)), ((0, 0, 0), (0, 1, 0), (0, 0, 2))]
    [part] = parse_stl(_binary_stl(tri))
    assert part.faces.shape == (2, 3)
    ascii_stl = "solid x\n" + "".join(
        "facet normal 0 0 1\nouter loop\n" + "".join(f"vertex {a} {b} {c}\n" for a, b, c in t) + "endloop\nendfacet\n"
        for t in tri) + "endsolid x\n"
    [part2] = parse_stl(ascii_stl.encode())
    assert np.allclose(part2.vertices, part.vertices)


@pytest.mark.parametrize("name, data, reason", [
    ("x.obj", b"v 0 0 0\nf 1 2 3\n", "does not exist"),
    ("x.obj", b"v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "finite"),
    ("x.obj", b"v 0 0\n", "not understood"),
    ("x.stl", b"solid x\nvertex 0 0 0\nvertex 1 1\n", "three numbers"),
    ("x.stl", b"\0" * 80 + struct.pack("<I", 1000), "claims 1000 triangles"),
    ("x.glb", b"glTF" + struct.pack("<II", 2, 999) + b"\0" * 12, "GLB header"),
    ("x.glb", b"not a glb at all....", "no glTF header"),
    ("x.exe", b"MZ", "choose a .glb, .obj or .stl"),
])
def test_bad_models_are_refused_with_a_reason(name, data, reason):
    with pytest.raises(ModelError, match=reason):
        load_user_model(name, data)


def test_a_model_that_is_too_large_is_refused_before_parsing():
    with pytest.raises(ModelError, match="larger than"):
        load_user_model("big.stl", b"\0" * (MAX_MODEL_BYTES + 1))


def test_a_valid_glb_passes_through_untouched():
    body = b"glTF" + struct.pack("<II", 2, 20) + struct.pack("<II", 0, 0x4E4F534A)
    assert load_user_model("m.glb", body) == body
