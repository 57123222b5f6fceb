"""3D models for the pose view: the bundled PCB board, and user models (GLB, OBJ, STL) checked before use.

A user model arrives as bytes from the page's upload button, never as a path: nothing from the
page touches the filesystem. Models are validated (size, format, finite vertices, face indices in
range) and scaled so their largest extent matches the bundled board's.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ASSETS = Path(__file__).resolve().parent / "assets"
BOARD_OBJ = ASSETS / "board.obj"
MAX_MODEL_BYTES = 32 * 1024 * 1024
"""Largest model accepted from the page (32 MiB)."""
MAX_TRIANGLES = 500_000
BOARD_EXTENT = 0.8
"""Largest dimension of the bundled board, scene units; user models are scaled to it."""

PART_COLOURS: dict[str, tuple[int, int, int]] = {
    "pcb": (20, 110, 50), "chip": (25, 25, 28), "pin1": (235, 235, 235), "connector": (185, 185, 190),
    "pad": (212, 175, 55), "silk": (245, 245, 245),
}


class ModelError(ValueError):
    """A model that cannot be shown; the message says why."""


@dataclass(frozen=True)
class MeshPart:
    name: str
    vertices: np.ndarray
    """V×3 float32."""
    faces: np.ndarray
    """F×3 uint32 (triangles)."""
    color: tuple[int, int, int]


def _colour(name: str) -> tuple[int, int, int]:
    for prefix, colour in PART_COLOURS.items():
        if name.startswith(prefix):
            return colour
    return (150, 160, 170)


def _check(vertices: np.ndarray, faces: np.ndarray, what: str) -> None:
    if len(vertices) == 0 or len(faces) == 0:
        raise ModelError(f"{what}: no geometry")
    if not np.all(np.isfinite(vertices)):
        raise ModelError(f"{what}: vertices are not all finite numbers")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ModelError(f"{what}: a face refers to a vertex that does not exist")
    if len(faces) > MAX_TRIANGLES:
        raise ModelError(f"{what}: {len(faces)} triangles is more than {MAX_TRIANGLES}")


def parse_obj(text: str) -> list[MeshPart]:
    """Wavefront OBJ: `v` and `f` lines (polygons fanned into triangles), one part per `o`/`g`."""
    vertices: list[tuple[float, float, float]] = []
    parts: dict[str, list[tuple[int, int, int]]] = {}
    current = "model"
    for lineno, line in enumerate(text.splitlines(), 1):
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        try:
            if fields[0] == "v":
                vertices.append((float(fields[1]), float(fields[2]), float(fields[3])))
            elif fields[0] in ("o", "g"):
                current = fields[1] if len(fields) > 1 else f"part{len(parts)}"
            elif fields[0] == "f":
                idx = [int(f.split("/")[0]) for f in fields[1:]]
                idx = [i - 1 if i > 0 else len(vertices) + i for i in idx]
                for k in range(1, len(idx) - 1):
                    parts.setdefault(current, []).append((idx[0], idx[k], idx[k + 1]))
        except (ValueError, IndexError):
            raise ModelError(f"OBJ line {lineno} is not understood: {line[:60]!r}") from None
    v = np.asarray(vertices, dtype=np.float32).reshape(-1, 3)
    out = []
    for name, tris in parts.items():
        f = np.asarray(tris, dtype=np.int64)
        _check(v, f, f"OBJ part {name!r}")
        used = np.unique(f)
        remap = np.full(len(v), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        out.append(MeshPart(name, v[used], remap[f].astype(np.uint32), _colour(name)))
    if not out:
        raise ModelError("OBJ: no faces")
    return out


def parse_stl(data: bytes) -> list[MeshPart]:
    """STL, binary or ASCII, as one part."""
    # Binary STL files may also start with "solid"; the exact size of the triangle table decides.
    n = struct.unpack_from("<I", data, 80)[0] if len(data) >= 84 else -1
    if n >= 0 and (84 + 50 * n == len(data) or not data[:5].lower().startswith(b"solid")):
        if n > MAX_TRIANGLES or 84 + 50 * n > len(data):
            raise ModelError(f"binary STL claims {n} triangles but holds {(len(data) - 84) // 50}")
        rec = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                            count=n, offset=84)
        v = rec["v"].reshape(-1, 3).astype(np.float32)
    else:
        try:
            text = data.decode("ascii")
        except UnicodeDecodeError:
            raise ModelError("STL is neither binary nor ASCII") from None
        rows = [line.split()[1:4] for line in text.splitlines() if line.strip().startswith("vertex")]
        try:
            v = np.asarray(rows, dtype=np.float32).reshape(-1, 3)
        except ValueError:
            raise ModelError("ASCII STL has a vertex line that is not three numbers") from None
        if len(v) % 3:
            raise ModelError("ASCII STL: vertices do not form whole triangles")
    f = np.arange(len(v), dtype=np.uint32).reshape(-1, 3)
    _check(v, f, "STL")
    return [MeshPart("model", v, f, (150, 160, 170))]


def check_glb(data: bytes) -> bytes:
    """A GLB passes when its header is glTF version 2 and its length matches."""
    if len(data) < 20 or data[:4] != b"glTF":
        raise ModelError("not a GLB file (no glTF header)")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2 or length != len(data):
        raise ModelError(f"GLB header says version {version} and {length} bytes; got {len(data)} bytes")
    return data


def normalise_parts(parts: list[MeshPart], extent: float = BOARD_EXTENT) -> list[MeshPart]:
    """Centres the model on its bounding box and scales its largest dimension to `extent`."""
    allv = np.concatenate([p.vertices for p in parts])
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    size = float((hi - lo).max())
    if size <= 0:
        raise ModelError("the model has no extent")
    centre, k = (lo + hi) / 2, extent / size
    return [MeshPart(p.name, ((p.vertices - centre) * k).astype(np.float32), p.faces, p.color) for p in parts]


def load_user_model(filename: str, data: bytes) -> list[MeshPart] | bytes:
    """Parts to draw (OBJ, STL) or checked GLB bytes; ModelError with a reason otherwise."""
    if len(data) > MAX_MODEL_BYTES:
        raise ModelError(f"{filename}: {len(data) / 1e6:.1f} MB is larger than {MAX_MODEL_BYTES / 1e6:.0f} MB")
    suffix = Path(filename).suffix.lower()
    if suffix == ".glb":
        return check_glb(data)
    if suffix == ".obj":
        return normalise_parts(parse_obj(data.decode("utf-8", errors="replace")))
    if suffix == ".stl":
        return normalise_parts(parse_stl(data))
    raise ModelError(f"{filename}: choose a .glb, .obj or .stl file")


def board_parts() -> list[MeshPart]:
    """The bundled PCB board (web/assets/board.obj), in board axes, scene units."""
    return parse_obj(BOARD_OBJ.read_text(encoding="utf-8"))
