"""Upstream VPG test-case files: ``MESH R G B X Y Z A B C`` per line (see the block-set README).

Orientation: ``R_world = Rx(A) @ Ry(B) @ Rz(C) @ P[mesh]`` with the per-mesh pre-rotation ``P`` of
``test_case_frame_fit.json``, applied to OBJ vertices relative to their bounding-box centre; the
test-case frame is base_link. Positions are metres, angles radians.

The 11 upstream files ship in the package's block-set folder (``test_cases_dir()``), this project's
packed scenes (``packed_scenes``, written once by scripts/make_packed_cases.py) in ``packed_cases_dir()``;
a scene request names one of them by file name (``test-10-obj-00.txt``, ``packed-cube_grid-00.txt``, or
without ``.txt``) or gives a file's path. ``write_test_case`` writes the format.
Where the request comes from another process (sim_node's ``/sim/reset``), the path must lie under a
configured root folder (``resolve_test_case(..., roots=...)``); in-process callers may name any file.
A file is read and checked completely (``read_test_case``) before anything uses it.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import stat
from typing import Sequence

import numpy as np

from vpg_sim_bridge.objects import MESH_NAMES, VENDORED_OBJECTS_DIR, objects_dir

FRAME_FIT_FILE = "test_case_frame_fit.json"
TEST_CASES_SUBDIR = "test-cases"
# This project's packed test cases: package data beside this module (not in the vendored block set,
# which holds upstream's files only).
PACKED_CASES_DIR = pathlib.Path(__file__).resolve().parent / "packed_cases"
# A line is ten numbers of at most ~26 characters each: 1 KiB a line is generous, and bounds what a
# request can make the node read.
MAX_LINE_BYTES = 1024
# Upstream files park the objects that fell off the table hundreds of metres down (z -1000 in
# test-10-obj-04); anything farther than this is no position in metres.
MAX_COORDINATE_M = 1.0e4
MAX_ANGLE_RAD = 2 * math.pi
MAX_PATH_CHARS = 4096  # PATH_MAX on Linux


class TestCaseError(ValueError):
    """A test-case request refused: the message names the file, the line and field, and what is wrong."""

    __test__ = False  # not a pytest test class, despite its name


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


def packed_cases_dir() -> pathlib.Path:
    """The folder of the shipped packed test cases (``packed-<family>-<k>.txt``), package data of
    vpg_sim_bridge, written against the package's own ``test_case_frame_fit.json``."""
    return PACKED_CASES_DIR


def packed_test_cases() -> list[pathlib.Path]:
    """The shipped packed test-case files, sorted."""
    return sorted(packed_cases_dir().glob("packed-*.txt"))


def shipped_test_case_roots() -> list[pathlib.Path]:
    """The folders of the shipped test cases: the package's own upstream ones and, where
    ``$VPG_OBJECTS_DIR`` is set, that copy's ``test-cases/``, then the packed cases (each resolved,
    without duplicates)."""
    roots = []
    for folder in (VENDORED_OBJECTS_DIR / TEST_CASES_SUBDIR, test_cases_dir(), packed_cases_dir()):
        folder = folder.resolve()
        if folder not in roots:
            roots.append(folder)
    return roots


def resolve_test_case(name_or_path: str | pathlib.Path,
                      roots: Sequence[str | pathlib.Path] | None = None) -> pathlib.Path:
    """The test-case file a request means.

    ``roots`` None (an in-process caller, who may read its own files): an existing file as given,
    else a bare file name (with or without ``.txt``) looked up in ``test_cases_dir()``, then in
    ``packed_cases_dir()``.

    ``roots`` given (a request from another process): a relative name is looked up under each root
    in turn (with or without ``.txt``), an absolute path taken as given; either way the path is
    resolved (symlinks and ``..``) and must then lie under one of the resolved roots. Nothing outside
    them is opened or even tested for existence.

    Why bare names: a node's ``test_case`` parameter and ``/sim/reset`` come from other processes and
    machines, where the package's install path is not known to the caller.
    """
    text = str(name_or_path)
    if not text.strip():
        raise TestCaseError("test_case is empty: give a test-case file name or path")
    if len(text) > MAX_PATH_CHARS:
        raise TestCaseError(f"test_case is {len(text)} characters long; a path has at most {MAX_PATH_CHARS}")
    if "\0" in text:
        raise TestCaseError(f"test_case {text[:80]!r} contains a NUL character")
    if roots is None:
        path = pathlib.Path(text).expanduser()
        if path.is_file():
            return path
        if path.is_dir():
            raise TestCaseError(f"test case {text} is a directory, not a test-case file")
        if len(path.parts) == 1:
            for folder in (test_cases_dir(), packed_cases_dir()):
                for candidate in (folder / path.name, folder / f"{path.name}.txt"):
                    if candidate.is_file():
                        return candidate
        raise FileNotFoundError(f"test case {text} not found: give a path to a test-case file, or the name "
                                f"of one in {test_cases_dir()} (e.g. {_example_names()}, ...) or in "
                                f"{packed_cases_dir()}")
    resolved_roots = [pathlib.Path(r).resolve() for r in roots]
    path = pathlib.Path(text)
    # (candidate, the roots it may resolve into): a relative name stays under the root it is joined
    # to, so a "..", or a symlink out of that root, refuses it even when it lands in another root.
    candidates = ([(path, resolved_roots)] if path.is_absolute() else
                  [(c, [root]) for root in resolved_roots for c in (root / path, root / f"{path}.txt")])
    inside = []
    for candidate, allowed in candidates:
        try:
            real = candidate.resolve()
        except (OSError, RuntimeError):  # a symlink loop
            real = None
        if real is None or not any(real.is_relative_to(root) for root in allowed):
            inside = []
            break
        inside.append(real)
    if not inside:
        raise TestCaseError(f"test case {text} is outside the test-case roots ({_roots_text(resolved_roots)}): "
                            "name a shipped case (e.g. test-10-obj-00.txt), or add the file's folder to "
                            "sim_node's test_case_roots parameter")
    for real in inside:
        if real.is_dir():
            raise TestCaseError(f"test case {text} is a directory, not a test-case file")
        if real.exists():
            return real  # read_test_case refuses what is not a regular file
    raise FileNotFoundError(f"test case {text} not found under the test-case roots ({_roots_text(resolved_roots)}); "
                            f"shipped cases are e.g. {_example_names()}, ...")


def _roots_text(roots: Sequence[pathlib.Path]) -> str:
    return ", ".join(str(r) for r in roots) or "none"


def _example_names() -> str:
    return ", ".join(p.name for p in upstream_test_cases()[:2])


def read_test_case_text(path: pathlib.Path, max_bytes: int) -> str:
    """The text of a regular file of at most ``max_bytes`` bytes (a FIFO, a device or a huge file
    would block or stall the reader: refused before reading)."""
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer; it is refused just below.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except IsADirectoryError:
        raise TestCaseError(f"test case {path} is a directory, not a test-case file") from None
    with os.fdopen(fd, "rb") as handle:
        info = os.fstat(handle.fileno())
        if stat.S_ISDIR(info.st_mode):
            raise TestCaseError(f"test case {path} is a directory, not a test-case file")
        if not stat.S_ISREG(info.st_mode):
            raise TestCaseError(f"test case {path} is not a regular file")
        if info.st_size > max_bytes:
            raise TestCaseError(f"test case {path} has {info.st_size} bytes; at most {max_bytes} are read "
                                f"({MAX_LINE_BYTES} a line for the allowed number of objects)")
        raw = handle.read(max_bytes + 1)
    if len(raw) > max_bytes:
        raise TestCaseError(f"test case {path} has more than {max_bytes} bytes")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise TestCaseError(f"test case {path} is not a text file (byte {error.start} is not UTF-8)") from None


# The nine numbers of a line, as messages name them (B is both a colour and an angle upstream).
_FIELD_NAMES = ("colour R", "colour G", "colour B", "position X", "position Y", "position Z",
                "angle A", "angle B", "angle C")


def read_test_case(path: pathlib.Path, frame_fit: dict[str, np.ndarray], max_objects: int | None = None,
                   shown_as: str | None = None) -> list[PlacedObject]:
    """Every object of the test-case file at ``path`` (parked ones too), in file order, named
    ``object_<line index>``; the whole file is checked first, and any fault refuses it all.

    Checked: at most ``max_objects`` object lines (and ``MAX_LINE_BYTES`` each), ten fields a line,
    a mesh of the block set, finite numbers, colours in 0..1, coordinates within ``MAX_COORDINATE_M``,
    angles within ``MAX_ANGLE_RAD``, and at least one object. Raises TestCaseError naming the line
    and field. ``shown_as``: the name the caller used, for the messages (default the path).
    """
    where = shown_as or str(path)
    max_bytes = MAX_LINE_BYTES * (max_objects + 16) if max_objects is not None else 1 << 24
    lines = [(number + 1, line) for number, line in enumerate(read_test_case_text(path, max_bytes).splitlines())
             if line.strip()]
    if not lines:
        raise TestCaseError(f"test case {where} holds no objects (the file is empty): each line must be "
                            "'MESH R G B X Y Z A B C'")
    if max_objects is not None and len(lines) > max_objects:
        raise TestCaseError(f"test case {where} has {len(lines)} object lines; at most max_objects = {max_objects} "
                            "are taken (a sim_node parameter)")
    objects = []
    for number, line in lines:
        fields = line.split()
        if len(fields) != 10:
            raise TestCaseError(f"test case {where}, line {number}: expected 10 fields 'MESH R G B X Y Z A B C', "
                                f"got {len(fields)}")
        mesh = fields[0]
        if mesh not in MESH_NAMES or mesh not in frame_fit:
            raise TestCaseError(f"test case {where}, line {number}: mesh {mesh[:40]!r} is not a block of the set "
                                f"({', '.join(m for m in MESH_NAMES if m in frame_fit)})")
        values = []
        for name, text in zip(_FIELD_NAMES, fields[1:]):
            try:
                value = float(text)
            except ValueError:
                raise TestCaseError(f"test case {where}, line {number}: {name} = {text[:40]!r} is not "
                                    "a number") from None
            if not math.isfinite(value):
                raise TestCaseError(f"test case {where}, line {number}: {name} = {text[:40]} is not "
                                    "a finite number")
            values.append(value)
        r, g, b, x, y, z, ea, eb, ec = values
        for name, value in zip("RGB", (r, g, b)):
            if not 0.0 <= value <= 1.0:
                raise TestCaseError(f"test case {where}, line {number}: colour {name} = {value:g} is outside 0..1")
        for name, value in zip("XYZ", (x, y, z)):
            if abs(value) > MAX_COORDINATE_M:
                raise TestCaseError(f"test case {where}, line {number}: position {name} = {value:g} m is beyond "
                                    f"{MAX_COORDINATE_M:g} m (metres in base_link)")
        for name, value in zip("ABC", (ea, eb, ec)):
            if abs(value) > MAX_ANGLE_RAD:
                raise TestCaseError(f"test case {where}, line {number}: angle {name} = {value:g} is outside "
                                    f"+-2 pi (radians)")
        rotation = rot_x(ea) @ rot_y(eb) @ rot_z(ec) @ frame_fit[mesh]
        objects.append(PlacedObject(f"object_{number - 1}", mesh, (r, g, b), (x, y, z), rotation))
    return objects


def parse_test_case(path: str | pathlib.Path, frame_fit: dict[str, np.ndarray] | None = None,
                    max_objects: int | None = None) -> list[PlacedObject]:
    """Every object of a test-case file (parked ones too), in file order, named ``object_<line>``;
    ``path`` as ``resolve_test_case`` takes it (no roots: an in-process caller), checked as
    ``read_test_case`` checks it."""
    resolved = resolve_test_case(path)
    frame_fit = frame_fit if frame_fit is not None else load_frame_fit()
    return read_test_case(resolved, frame_fit, max_objects, shown_as=str(path))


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


def euler_xyz(matrix: np.ndarray) -> tuple[float, float, float]:
    """Angles (a, b, c) rad with ``rot_x(a) @ rot_y(b) @ rot_z(c) == matrix`` (a 3x3 rotation); b in
    [-pi/2, pi/2], a and c in (-pi, pi]; at b = +-pi/2 (where only a + c or a - c is defined) c = 0."""
    m = np.asarray(matrix, dtype=np.float64)
    cos_b = math.hypot(float(m[0, 0]), float(m[0, 1]))
    b = math.atan2(float(m[0, 2]), cos_b)  # not asin: that loses half the digits near +-pi/2
    # Below sqrt(eps) a and c apart are less certain than a +- c (what remains at the lock): the
    # angles then give the matrix to about 1e-8 either way.
    if cos_b < 1e-8:
        return math.atan2(float(m[2, 1]), float(m[1, 1])), b, 0.0
    return math.atan2(-float(m[1, 2]), float(m[2, 2])), b, math.atan2(-float(m[0, 1]), float(m[0, 0]))


def write_test_case(objects: Sequence[PlacedObject], path: str | pathlib.Path,
                    frame_fit: dict[str, np.ndarray]) -> pathlib.Path:
    """Write ``objects`` as an upstream-format test-case file, the inverse of ``read_test_case``:
    one line ``MESH R G B X Y Z A B C`` per object, in order (names are not stored: reading names
    them ``object_<line index>``), angles such that ``Rx(A) @ Ry(B) @ Rz(C) @ P[mesh]`` is the
    object's rotation. Numbers are written in full (shortest round-trip form), so reading the file
    back gives the same poses to rounding: exactly for a rotation of the form R @ P[mesh] (any
    rotation, for every mesh but 2.obj, whose fitted P is written to 4 digits; for it others come
    back within about 1e-4). Written to a temporary file first, then moved into place.

    Raises ValueError for a mesh without a frame fit, a rotation that is not one, or a value that
    ``read_test_case`` would refuse.
    """
    lines = []
    for index, obj in enumerate(objects):
        where = f"object {index} ({obj.name})"
        if obj.mesh not in MESH_NAMES or obj.mesh not in frame_fit:
            raise ValueError(f"{where}: mesh {obj.mesh!r} has no frame fit; the block set has "
                             f"{', '.join(m for m in MESH_NAMES if m in frame_fit)}")
        rotation = np.asarray(obj.rotation, dtype=np.float64)
        if rotation.shape != (3, 3):
            raise ValueError(f"{where}: rotation is not a 3x3 rotation matrix (shape {rotation.shape})")
        euler = rotation @ np.linalg.inv(frame_fit[obj.mesh])
        # The fitted P of 2.obj is written to 4 digits (orthonormal to 6e-5): a looser test than 1e-6,
        # which still refuses anything that is no rotation.
        if not np.allclose(euler.T @ euler, np.eye(3), atol=1e-3) or np.linalg.det(euler) < 0:
            raise ValueError(f"{where}: rotation is not a 3x3 rotation matrix")
        a, b, c = euler_xyz(euler)
        values = [*obj.color_rgb, *obj.position]
        if not all(math.isfinite(v) for v in values) or not all(0.0 <= v <= 1.0 for v in obj.color_rgb) \
                or any(abs(v) > MAX_COORDINATE_M for v in obj.position):
            raise ValueError(f"{where}: colour must be in 0..1 and the position finite metres within "
                             f"{MAX_COORDINATE_M:g} m, got colour {obj.color_rgb}, position {obj.position}")
        lines.append(" ".join([obj.mesh, *(repr(float(v) + 0.0) for v in (*values, a, b, c))]))
    if not lines:
        raise ValueError("a test case needs at least one object")
    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)
    return path
