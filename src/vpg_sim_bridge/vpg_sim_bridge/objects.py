"""The VPG block set: meshes re-centred on their bounding boxes, colours, masses, collision files.

Meshes are read from the block-set folder this package carries (``vpg_sim_bridge/vpg_objects``:
the upstream VPG meshes and test cases, BSD 2-Clause, with their licence and README), or from
``$VPG_OBJECTS_DIR`` where that is set; re-centred copies and the arch's convex decomposition are
cached under ``$XDG_CACHE_HOME/vpg_sim_bridge`` (with the upstream licence beside them), keyed by
the source file's content, so a changed mesh is re-processed. Nothing here needs PyBullet.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
import pathlib
import shutil

import numpy as np

# Upstream Tableau palette, RGB 0..1; object index i uses entry i % 10.
UPSTREAM_COLORS = tuple(tuple(c / 255.0 for c in rgb) for rgb in (
    (78, 121, 167), (89, 161, 79), (156, 117, 95), (242, 142, 43), (237, 201, 72),
    (186, 176, 172), (255, 87, 89), (176, 122, 161), (118, 183, 178), (255, 157, 167)))
MESH_NAMES = ("0.obj", "1.obj", "2.obj", "3.obj", "4.obj", "6.obj", "7.obj", "8.obj")
# Concave meshes whose collision shape is a convex decomposition (see arch_convex_parts).
CONCAVE_MESHES = frozenset({"1.obj"})
# Blocks that are (to a fraction of a millimetre) a PyBullet primitive in their re-centred OBJ frame:
# boxes, and the cylinder with its axis along z.
PRIMITIVE_MESHES = {"3.obj": "box", "4.obj": "box", "6.obj": "box", "8.obj": "cylinder"}
LICENCE_FILE = "LICENSE-vpg-BSD-2-Clause.txt"
WOOD_DENSITY_KG_M3 = 600.0


# Package data (setup.py's package_data), next to this module in the source tree and in an install.
VENDORED_OBJECTS_DIR = pathlib.Path(__file__).resolve().parent / "vpg_objects"
OBJECTS_DIR_ENV = "VPG_OBJECTS_DIR"


def objects_dir() -> pathlib.Path:
    """The block-set folder: ``$VPG_OBJECTS_DIR`` where set (a copy with the same layout), else the
    one this package carries (``VENDORED_OBJECTS_DIR``)."""
    override = os.environ.get(OBJECTS_DIR_ENV)
    if override:
        path = pathlib.Path(override).expanduser()
        if not (path / "blocks").is_dir():
            raise FileNotFoundError(f"{OBJECTS_DIR_ENV}={override}: {path / 'blocks'} is not a folder; point "
                                    f"{OBJECTS_DIR_ENV} at a VPG block-set folder (blocks/, test-cases/, "
                                    f"test_case_frame_fit.json), or unset it to use {VENDORED_OBJECTS_DIR}")
        return path
    if not (VENDORED_OBJECTS_DIR / "blocks").is_dir():
        raise FileNotFoundError(f"{VENDORED_OBJECTS_DIR / 'blocks'} is missing: this vpg_sim_bridge install lacks "
                                f"its package data; reinstall it (`make setup`, or colcon build), or set "
                                f"{OBJECTS_DIR_ENV} to a VPG block-set folder")
    return VENDORED_OBJECTS_DIR


def cache_dir() -> pathlib.Path:
    base = pathlib.Path(os.environ.get("XDG_CACHE_HOME", pathlib.Path.home() / ".cache"))
    path = base / "vpg_sim_bridge"
    path.mkdir(parents=True, exist_ok=True)
    return path


@dataclasses.dataclass(frozen=True)
class TriangleMesh:
    """Vertices (V, 3) metres, relative to the bounding-box centre, and triangles (F, 3) int."""

    vertices: np.ndarray
    faces: np.ndarray

    @property
    def extents_m(self) -> np.ndarray:
        return self.vertices.max(axis=0) - self.vertices.min(axis=0)

    def volume_m3(self) -> float:
        v = self.vertices[self.faces]
        return float(abs(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum()) / 6.0)


@dataclasses.dataclass(frozen=True)
class BlockAsset:
    """Files and physical properties of one block mesh, ready for PyBullet."""

    mesh: str
    visual_path: pathlib.Path
    collision_path: pathlib.Path
    triangles: TriangleMesh
    mass_kg: float
    primitive: str = ""  # "box" / "cylinder" where the collision shape is that primitive of the extents


def read_obj(path: pathlib.Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (F, 3) of a Wavefront OBJ (polygons fanned into triangles)."""
    vertices, faces = [], []
    for line in path.read_text().splitlines():
        fields = line.split()
        if not fields:
            continue
        if fields[0] == "v":
            vertices.append([float(x) for x in fields[1:4]])
        elif fields[0] == "f":
            idx = [int(f.split("/")[0]) for f in fields[1:]]
            idx = [i - 1 if i > 0 else len(vertices) + i for i in idx]
            faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    if not vertices or not faces:
        raise ValueError(f"{path} has no vertices or faces")
    return np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)


def write_obj(path: pathlib.Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    lines = ["# VPG block (BSD 2-Clause, see LICENSE-vpg-BSD-2-Clause.txt), re-centred on its bounding box"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def load_block_asset(mesh: str, source_dir: pathlib.Path | None = None) -> BlockAsset:
    """Re-centred visual OBJ, collision OBJ (VHACD for concave meshes) and mass of one block."""
    if mesh not in MESH_NAMES:
        raise ValueError(f"unknown block mesh {mesh!r}; the block set has {', '.join(MESH_NAMES)}")
    source_dir = source_dir or objects_dir()
    source = source_dir / "blocks" / mesh
    raw = source.read_bytes()
    digest = hashlib.sha1(raw).hexdigest()[:12]
    vertices, faces = read_obj(source)
    centre = (vertices.max(axis=0) + vertices.min(axis=0)) / 2.0
    vertices = vertices - centre
    out = cache_dir()
    licence = source_dir / LICENCE_FILE
    if licence.is_file() and not (out / LICENCE_FILE).is_file():
        shutil.copyfile(licence, out / LICENCE_FILE)
    stem = mesh.removesuffix(".obj")
    visual = out / f"{stem}_{digest}_centred.obj"
    if not visual.is_file():
        write_obj(visual, vertices, faces)
    collision = visual
    if mesh in CONCAVE_MESHES:
        collision = out / f"{stem}_{digest}_convex_parts4.obj"
        if not collision.is_file():
            write_convex_parts(collision, arch_convex_parts(vertices))
    triangles = TriangleMesh(vertices, faces)
    return BlockAsset(mesh, visual, collision, triangles, WOOD_DENSITY_KG_M3 * triangles.volume_m3(),
                      PRIMITIVE_MESHES.get(mesh, ""))


def arch_convex_parts(vertices: np.ndarray, sectors: int = 4) -> list[np.ndarray]:
    """Convex pieces (each an (8..10, 3) vertex array) of the arch block, centred vertices in metres.

    Why not ``pybullet.vhacd``: on this mesh it returns 2-4 hulls at any setting tried (resolution up to
    1e6, concavity down to 1e-5), which fill the tunnel, so blocks placed inside an arch in the test
    cases would be pushed out. The arch is a box with a half-cylinder tunnel along y (radius = half the
    box height, axis on the bottom face, centred in x), so it is cut into two pillars, and the part
    above the tunnel into angular sectors around the tunnel axis whose inner side is the chord of the
    arc (deviation from the true arc: r (1 - cos(pi / 2 sectors)), 1.9 mm for 4 sectors; each part costs
    contact time: 12 sectors made a pile of arches 4x slower than 6, and arches are the costliest block).
    """
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    x0, x1, z0, z1 = lo[0], hi[0], lo[2], hi[2]
    y0, y1 = lo[1], hi[1]
    radius = (z1 - z0) / 2.0
    cx, cz = (x0 + x1) / 2.0, z0
    sections = [np.array([[x0, z0], [cx - radius, z0], [cx - radius, z1], [x0, z1]]),
                np.array([[cx + radius, z0], [x1, z0], [x1, z1], [cx + radius, z1]])]
    for k in range(sectors):
        a0, a1 = np.pi * k / sectors, np.pi * (k + 1) / sectors
        points = [(cx + radius * np.cos(a), cz + radius * np.sin(a)) for a in (a0, a1)]
        # Where the two sector rays leave the square [cx - r, cx + r] x [z0, z1], plus the corners between.
        for a in (a0, a1):
            d = np.array([np.cos(a), np.sin(a)])
            t = min(radius / abs(d[0]) if abs(d[0]) > 1e-12 else np.inf, 2 * radius / d[1] if d[1] > 1e-12 else np.inf)
            points.append((cx + t * d[0], cz + t * d[1]))
        for corner in ((cx + radius, z1), (cx - radius, z1)):
            angle = np.arctan2(corner[1] - cz, corner[0] - cx)
            if a0 < angle < a1:
                points.append(corner)
        sections.append(np.array(points))
    parts = []
    for section in sections:
        # Order the convex section's corners by angle about its centroid so they bound the polygon.
        centre = section.mean(axis=0)
        section = section[np.argsort(np.arctan2(section[:, 1] - centre[1], section[:, 0] - centre[0]))]
        parts.append(np.array([[x, y, z] for y in (y0, y1) for x, z in section]))
    return parts


def write_convex_parts(path: pathlib.Path, parts: list[np.ndarray]) -> None:
    """An OBJ of convex prisms, one ``o`` group each (the layout PyBullet reads as a compound).

    Each part holds its section polygon twice (first at one y, then the other), corners in order.
    """
    lines = ["# Convex decomposition of a VPG block (BSD 2-Clause, see LICENSE-vpg-BSD-2-Clause.txt)"]
    offset = 1
    for index, points in enumerate(parts):
        n = len(points) // 2
        lines.append(f"o part_{index}")
        lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in points]
        lines.append("f " + " ".join(str(offset + k) for k in range(n)))
        lines.append("f " + " ".join(str(offset + n + k) for k in reversed(range(n))))
        for k in range(n):
            k1 = (k + 1) % n
            lines.append(f"f {offset + k} {offset + k1} {offset + n + k1} {offset + n + k}")
        offset += len(points)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)
