"""Upstream VPG test-case files: ``MESH R G B X Y Z A B C`` per line (see the block-set README).

Orientation: ``R_world = Rx(A) @ Ry(B) @ Rz(C) @ P[mesh]`` with the per-mesh pre-rotation ``P`` of
``test_case_frame_fit.json``, applied to OBJ vertices relative to their bounding-box centre; the
test-case frame is base_link. Positions are metres, angles radians.

The 11 upstream files ship in the package's block-set folder (``test_cases_dir()``); a scene request
names one of them by file name (``test-10-obj-00.txt``, or without ``.txt``) or gives any file's path.
"""
from __future__ import annotations

import dataclasses
import json
import pathlib

import numpy as np

from vpg_sim_bridge.objects import objects_dir

FRAME_FIT_FILE = "test_case_frame_fit.json"
TEST_CASES_SUBDIR = "test-cases"


@dataclasses.dataclass(frozen=True)
class PlacedObject:
    """One object of a scene description: mesh, colour (RGB 0..1) and pose in base_link."""

    name: str
    mesh: str
    color_rgb: tuple[float, float, float]
    position: tuple[float, float, float]
    rotation: np.ndarray  # 3x3, base_link <- re-centred OBJ frame


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def load_frame_fit(path: pathlib.Path | None = None) -> dict[str, np.ndarray]:
    """Per-mesh pre-rotation P (3x3) from ``test_case_frame_fit.json``."""
    path = path or objects_dir() / FRAME_FIT_FILE
    data = json.loads(pathlib.Path(path).read_text())
    return {mesh: np.asarray(entry["matrix"], dtype=np.float64)
            for mesh, entry in data["P_apply_to_obj_vertices_first"].items()}


def test_cases_dir() -> pathlib.Path:
    """The folder of the upstream test-case files (``test-cases/`` of ``objects.objects_dir()``)."""
    return objects_dir() / TEST_CASES_SUBDIR


# Its name starts with "test": a test module that imports it must not have pytest collect it.
test_cases_dir.__test__ = False


def resolve_test_case(name_or_path: str | pathlib.Path) -> pathlib.Path:
    """The test-case file a request means: an existing file as given, else a bare file name (with or
    without ``.txt``) looked up in ``test_cases_dir()``.

    Why bare names: a node's ``test_case`` parameter and ``/sim/reset`` come from other processes and
    machines, where the package's install path is not known to the caller.
    """
    path = pathlib.Path(name_or_path).expanduser()
    if path.is_file():
        return path
    if len(path.parts) == 1:
        folder = test_cases_dir()
        for candidate in (folder / path.name, folder / f"{path.name}.txt"):
            if candidate.is_file():
                return candidate
    names = ", ".join(p.name for p in upstream_test_cases()[:2])
    raise FileNotFoundError(f"test case {name_or_path} not found: give a path to a test-case file, or the name of "
                            f"one in {test_cases_dir()} (e.g. {names}, ...)")


def parse_test_case(path: str | pathlib.Path, frame_fit: dict[str, np.ndarray] | None = None) -> list[PlacedObject]:
    """Every object of a test-case file (parked ones too), in file order, named ``object_<line>``;
    ``path`` as ``resolve_test_case`` takes it."""
    path = resolve_test_case(path)
    frame_fit = frame_fit if frame_fit is not None else load_frame_fit()
    objects = []
    for number, line in enumerate(path.read_text().splitlines()):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != 10:
            raise ValueError(f"{path}:{number + 1}: expected 'MESH R G B X Y Z A B C', got {len(fields)} fields")
        mesh = fields[0]
        if mesh not in frame_fit:
            raise ValueError(f"{path}:{number + 1}: mesh {mesh} has no frame fit in {FRAME_FIT_FILE}")
        r, g, b, x, y, z, ea, eb, ec = (float(v) for v in fields[1:])
        rotation = rot_x(ea) @ rot_y(eb) @ rot_z(ec) @ frame_fit[mesh]
        objects.append(PlacedObject(f"object_{number}", mesh, (r, g, b), (x, y, z), rotation))
    return objects


def shifted_arrangement(placed: list[PlacedObject], seed: int, max_shift_m: float = 0.003,
                        max_yaw_rad: float = np.radians(3.0)) -> list[PlacedObject]:
    """The whole arrangement moved rigidly by a seeded offset (up to ``max_shift_m`` in x and y) and
    turned about its centroid by up to ``max_yaw_rad``; seed 0 returns it as written.

    Why: a test-case file is one exact scene, and the in-process cell is deterministic, so repeated
    test runs of a file would be copies. A rigid move keeps every contact of the arrangement (no
    object can end up inside another) while the heightmap cells and rotation bins fall
    differently, as they do when a person sets the scene up again on a real table.
    """
    if seed == 0 or not placed:
        return list(placed)
    rng = np.random.default_rng(seed)
    dx, dy = rng.uniform(-max_shift_m, max_shift_m, size=2)
    yaw = rng.uniform(-max_yaw_rad, max_yaw_rad)
    turn = rot_z(yaw)
    centre = np.mean([o.position for o in placed], axis=0)
    moved = []
    for obj in placed:
        offset = np.asarray(obj.position) - centre
        x, y, _ = centre + turn @ offset + (dx, dy, 0.0)
        moved.append(dataclasses.replace(obj, position=(float(x), float(y), float(obj.position[2])),
                                         rotation=turn @ obj.rotation))
    return moved


def upstream_test_cases() -> list[pathlib.Path]:
    """The 11 upstream test-case files, sorted."""
    return sorted(test_cases_dir().glob("test-10-obj-*.txt"))
