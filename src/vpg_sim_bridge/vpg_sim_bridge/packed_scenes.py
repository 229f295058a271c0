"""Packed scenes (pure NumPy): blocks set flush against each other on the table, seeded.

The scenes VPG's pushing is for: a block whose neighbours stand within a millimetre on every
graspable side leaves no room for an open finger, so no grasp can start until a push has made
room. ``packed_scene(workspace, seed, family)`` returns such an arrangement, resting as placed:

- ``cube_grid``: 2x2, 2x3 or 3x3 cubes (5 cm), 0.5-1 mm apart;
- ``plank_row``: 3-5 planks (10 x 5 x 2.5 cm) lying flat, long sides 0.5-1 mm apart;
- ``long_blocks``: 2-4 long blocks (10 x 5 x 5 cm) lying on a long side, long sides 0.5-1 mm apart;
- ``mixed``: two rows of 2-3 blocks each (cubes, planks, long blocks, arches; every one 5 cm deep
  across its row), 0.5-1 mm apart along and across the rows, at least two kinds of block;
- ``pack_with_clutter``: one pack of the families above (at most six blocks) plus 2-4 loose
  blocks (cubes, planks, long blocks, arches, standing cylinders) on the free table, at least
  ``clutter_clearance_m`` from the pack and from each other;
- ``locked_grid``: a 2x2 or 2x3 grid of one kind longer than the jaw opens (planks lying flat, or
  long blocks on a long side), rows end to end with long sides against the next row, 0.5-1 mm
  apart, so every block has a neighbour along a long side and at an end. Given only when asked
  for (``family="locked_grid"``): a request without a family draws from ``DRAWN_FAMILIES``, which
  keeps the default draw's scenes as they were. Its corner blocks still admit a grasp across the
  corner (docs/packed_scenes.md); only the middle blocks of a 2x3 are locked.

Frames and units: base_link, metres, radians. The pack's centre and yaw are random, with every
block's footprint at least ``margin_m`` inside the workspace. Each block lies flat at rest on the
table (z = table + half its height, in the orientation that gives that height), colours are
distinct palette entries within a scene, names ``object_<i>``. The same seed gives the same list.
Only blocks that rest flat on a face and have flat vertical sides are used: the prism, slab and
half-cylinder meshes are left out (their faces are not flush-packable).
"""
from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from vpg_perception.cell_config import Workspace
from vpg_sim_bridge.objects import UPSTREAM_COLORS, objects_dir, read_obj
from vpg_sim_bridge.test_cases import PlacedObject, rot_y, rot_z

# The families a request without one draws from. Kept as they are when families are added: the
# default "packed" draw (training runs, their resumes and evaluations) must give the same scenes.
DRAWN_FAMILIES = ("cube_grid", "plank_row", "long_blocks", "mixed", "pack_with_clutter")
# Every family a request may name; those past DRAWN_FAMILIES are given only when asked for.
FAMILIES = DRAWN_FAMILIES + ("locked_grid",)
# The families a pack_with_clutter scene draws its pack from.
PACK_FAMILIES = DRAWN_FAMILIES[:4]


@dataclasses.dataclass(frozen=True)
class Block:
    """A block kind as packs use it: mesh and the rotation (base_link <- re-centred OBJ frame, before
    the pack's yaw) that lays it flat with its longer side along +x."""

    kind: str
    mesh: str
    rotation: np.ndarray
    # How far the cell's collision shape reaches beyond the mesh on every side: the arch collides as
    # convex mesh parts, which PyBullet grows by its 1 mm margin (measured: it rests 0.99 mm above
    # the table); boxes and cylinders are exact primitives. Packs keep their gaps from this surface,
    # and a block rests this much higher, so nothing moves when the scene starts.
    margin_m: float = 0.0


BLOCKS = {
    "cube": Block("cube", "4.obj", np.eye(3)),
    "plank": Block("plank", "3.obj", np.eye(3)),  # 10 x 5 x 2.5 cm as meshed
    "long": Block("long", "6.obj", rot_y(math.pi / 2)),  # meshed standing (5 x 5 x 10 cm)
    "arch": Block("arch", "1.obj", np.eye(3), margin_m=0.001),  # on its pillars, tunnel open to the table
    "cylinder": Block("cylinder", "8.obj", np.eye(3)),  # standing on a flat end
}
MIXED_KINDS = ("cube", "plank", "long", "arch")
CLUTTER_KINDS = ("cube", "plank", "long", "arch", "cylinder")


@dataclasses.dataclass(frozen=True)
class PackSettings:
    """How packs are laid out (metres)."""

    # Every footprint corner at least this far inside the workspace: room for a push stroke that
    # starts beside the pack, and for the fingers of a grasp on its outer blocks.
    margin_m: float = 0.05
    min_gap_m: float = 0.0005
    max_gap_m: float = 0.001
    # Loose objects of pack_with_clutter: footprints at least this far from the pack and from each
    # other (more than a finger pad, 12 mm, so they are no neighbours to the pack).
    clutter_clearance_m: float = 0.03
    # Placement attempts per loose object, and pack placements tried, before the workspace counts
    # as too small for the scene.
    clutter_tries: int = 200


@functools.lru_cache(maxsize=None)
def _mesh_extents(mesh: str) -> tuple[float, float, float]:
    vertices, _ = read_obj(objects_dir() / "blocks" / mesh)
    return tuple(float(e) for e in vertices.max(axis=0) - vertices.min(axis=0))


def block_size(kind: str) -> tuple[float, float, float]:
    """(length along x, depth along y, height) m of ``kind`` laid flat as ``BLOCKS`` lays it, its
    collision margin included."""
    block = BLOCKS[kind]
    size = np.abs(block.rotation) @ np.asarray(_mesh_extents(block.mesh)) + 2.0 * block.margin_m
    return tuple(float(v) for v in size)


@dataclasses.dataclass(frozen=True)
class _Slot:
    """One block of a layout: its kind and footprint centre (m) in the layout frame."""

    kind: str
    x: float
    y: float


def _gap(rng: np.random.Generator, settings: PackSettings) -> float:
    return float(rng.uniform(settings.min_gap_m, settings.max_gap_m))


def _grid(rng, rows: int, cols: int, kind: str, settings: PackSettings) -> list[_Slot]:
    length, depth, _ = block_size(kind)
    # Centres: one block size plus a fresh gap apart, along each axis.
    xs = np.cumsum([length / 2.0] + [length + _gap(rng, settings) for _ in range(cols - 1)])
    ys = np.cumsum([depth / 2.0] + [depth + _gap(rng, settings) for _ in range(rows - 1)])
    return [_Slot(kind, float(x), float(y)) for y in ys for x in xs]


def _cube_grid(rng, settings: PackSettings, small: bool = False) -> list[_Slot]:
    shapes = ((2, 2), (2, 3)) if small else ((2, 2), (2, 3), (3, 3))
    rows, cols = shapes[int(rng.integers(len(shapes)))]
    return _grid(rng, rows, cols, "cube", settings)


def _plank_row(rng, settings: PackSettings, small: bool = False) -> list[_Slot]:
    return _grid(rng, int(rng.integers(3, 6)), 1, "plank", settings)


def _long_blocks(rng, settings: PackSettings, small: bool = False) -> list[_Slot]:
    return _grid(rng, int(rng.integers(2, 5)), 1, "long", settings)


def _mixed(rng, settings: PackSettings, small: bool = False) -> list[_Slot]:
    while True:
        rows = [[MIXED_KINDS[int(k)] for k in rng.integers(len(MIXED_KINDS), size=int(rng.integers(2, 4)))]
                for _ in range(2)]
        if len({kind for row in rows for kind in row}) >= 2:
            break
    slots = []
    y = 0.0
    for row in rows:
        x = 0.0
        for kind in row:
            length, depth, _ = block_size(kind)
            slots.append(_Slot(kind, x + length / 2.0, y + depth / 2.0))
            x += length + _gap(rng, settings)
        y += max(block_size(kind)[1] for kind in row) + _gap(rng, settings)
    return slots


def _locked_grid(rng, settings: PackSettings, small: bool = False) -> list[_Slot]:
    # Rows of blocks longer than the jaw opens, end to end, long sides against the next row.
    kind = ("plank", "long")[int(rng.integers(2))]
    rows, cols = ((2, 2), (2, 3))[int(rng.integers(2))]
    return _grid(rng, rows, cols, kind, settings)


_LAYOUTS = {"cube_grid": _cube_grid, "plank_row": _plank_row, "long_blocks": _long_blocks, "mixed": _mixed,
            "locked_grid": _locked_grid}


def footprint(kind: str, x: float, y: float, yaw: float, inflate_m: float = 0.0) -> np.ndarray:
    """(4, 2) corners (m) of the rectangle a ``kind`` block covers on the table, centred at (x, y)
    and turned by ``yaw`` (rad), grown by ``inflate_m`` on every side."""
    length, depth, _ = block_size(kind)
    hx, hy = length / 2.0 + inflate_m, depth / 2.0 + inflate_m
    corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = math.cos(yaw), math.sin(yaw)
    return corners @ np.array([[c, s], [-s, c]]) + (x, y)


def rectangles_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two convex quadrilaterals ((4, 2) corners in order) overlap (separating-axis test)."""
    for poly in (a, b):
        for k in range(4):
            edge = poly[(k + 1) % 4] - poly[k]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def _place_pack(rng, slots: list[_Slot], workspace: Workspace, settings: PackSettings
                ) -> list[tuple[str, float, float, float]]:
    """(kind, x, y, yaw) in base_link of a layout moved to a random centre and turned by a random yaw,
    every footprint ``margin_m`` inside the workspace."""
    yaw = float(rng.uniform(0.0, 2.0 * math.pi))
    corners = np.concatenate([footprint(s.kind, s.x, s.y, 0.0) for s in slots])
    middle = (corners.min(axis=0) + corners.max(axis=0)) / 2.0
    c, s = math.cos(yaw), math.sin(yaw)
    turn = np.array([[c, -s], [s, c]])
    turned = (corners - middle) @ turn.T
    lo = np.array([workspace.x_min, workspace.y_min]) + settings.margin_m - turned.min(axis=0)
    hi = np.array([workspace.x_max, workspace.y_max]) - settings.margin_m - turned.max(axis=0)
    if np.any(lo > hi):
        size = turned.max(axis=0) - turned.min(axis=0)
        raise ValueError(f"a pack of {size[0]:.3f} x {size[1]:.3f} m does not fit {settings.margin_m:g} m inside the "
                         f"workspace (x {workspace.x_min:g}..{workspace.x_max:g}, y {workspace.y_min:g}.."
                         f"{workspace.y_max:g}); use a larger workspace or a smaller margin_m")
    centre = rng.uniform(lo, hi)
    placed = []
    for slot in slots:
        x, y = turn @ (np.array([slot.x, slot.y]) - middle) + centre
        placed.append((slot.kind, float(x), float(y), yaw))
    return placed


def _place_clutter(rng, pack: list[tuple[str, float, float, float]], count: int, workspace: Workspace,
                   settings: PackSettings) -> list[tuple[str, float, float, float]]:
    half = settings.clutter_clearance_m / 2.0
    # Inflating both rectangles by half the clearance: apart then means at least the clearance apart.
    taken = [footprint(kind, x, y, yaw, half) for kind, x, y, yaw in pack]
    loose = []
    for _ in range(count):
        kind = CLUTTER_KINDS[int(rng.integers(len(CLUTTER_KINDS)))]
        for _ in range(settings.clutter_tries):
            yaw = float(rng.uniform(0.0, 2.0 * math.pi))
            corners = footprint(kind, 0.0, 0.0, yaw)
            lo = np.array([workspace.x_min, workspace.y_min]) + settings.margin_m - corners.min(axis=0)
            hi = np.array([workspace.x_max, workspace.y_max]) - settings.margin_m - corners.max(axis=0)
            if np.any(lo > hi):
                continue
            x, y = (float(v) for v in rng.uniform(lo, hi))
            grown = footprint(kind, x, y, yaw, half)
            if not any(rectangles_overlap(grown, other) for other in taken):
                taken.append(grown)
                loose.append((kind, x, y, yaw))
                break
        else:
            raise ValueError(f"no room for loose object {len(loose) + 1} of {count} at "
                             f"{settings.clutter_clearance_m:g} m from the pack and the others in the workspace "
                             f"(x {workspace.x_min:g}..{workspace.x_max:g}, y {workspace.y_min:g}..{workspace.y_max:g})")
    return loose


def check_family(family: str | None) -> str | None:
    """``family`` if it is one of ``FAMILIES`` (or None: drawn from the seed); else ValueError."""
    if family is not None and family not in FAMILIES:
        raise ValueError(f"unknown packed-scene family {family!r}: the families are {', '.join(FAMILIES)}")
    return family


def packed_scene(workspace: Workspace, seed: int, family: str | None = None, table_height_m: float = 0.0,
                 settings: PackSettings = PackSettings()) -> list[PlacedObject]:
    """A packed scene of ``family`` (None: drawn from ``seed`` among ``DRAWN_FAMILIES``) resting on
    the table at ``table_height_m`` (base_link z of the table top; 0 in the simulated cell, whose
    test cases are written with the table at z = 0). The same seed (and family) gives the same list.

    The family is always drawn first, so ``packed_scene(ws, s)`` equals ``packed_scene(ws, s, f)``
    where seed ``s`` draws family ``f``; a family outside ``DRAWN_FAMILIES`` takes that first number
    too, so adding one shifts nothing the others draw. Raises ValueError for an unknown family or a
    workspace too small for the scene.
    """
    check_family(family)
    rng = np.random.default_rng(int(seed))
    drawn = DRAWN_FAMILIES[int(rng.integers(len(DRAWN_FAMILIES)))]
    family = family or drawn
    clutter = family == "pack_with_clutter"
    layout_family = PACK_FAMILIES[int(rng.integers(len(PACK_FAMILIES)))] if clutter else family
    slots = _LAYOUTS[layout_family](rng, settings, small=clutter)
    placed = _place_pack(rng, slots, workspace, settings)
    if clutter:
        count = int(rng.integers(2, 5))
        # A pack in the middle can leave too little table around it: move the pack and try again.
        for attempt in range(settings.clutter_tries):
            try:
                placed += _place_clutter(rng, placed, count, workspace, settings)
                break
            except ValueError:
                if attempt == settings.clutter_tries - 1:
                    raise
                placed = _place_pack(rng, slots, workspace, settings)
    # At most 9 pack blocks, or 6 + 4 with clutter: one palette colour each.
    colours = rng.permutation(len(UPSTREAM_COLORS))
    objects = []
    for i, (kind, x, y, yaw) in enumerate(placed):
        block = BLOCKS[kind]
        height = block_size(kind)[2]
        # Resting on the table: the collision shape's bottom (mesh bottom - margin) at the table top.
        objects.append(PlacedObject(f"object_{i}", block.mesh, UPSTREAM_COLORS[int(colours[i])],
                                    (x, y, table_height_m + height / 2.0), rot_z(yaw) @ block.rotation))
    return objects



def flush_cube_grid(centre_xy: tuple[float, float] = (-0.5, 0.0), cube_m: float = 0.0501,
                    gap_m: float = 0.001) -> list[PlacedObject]:
    """A fixed 3 x 3 grid of 5 cm cubes (4.obj) ``gap_m`` apart around ``centre_xy``, on the table at
    z = 0, unrotated: the one pack forced-primitive experiments and tests use
    (scripts/guarded_pack_grasps.py, scripts/corner_pinch_window.py). ``object_{3 i + j}`` is the
    cube in column i (along x) and row j (along y), so ``object_0`` is the (-x, -y) corner."""
    step = cube_m + gap_m
    return [PlacedObject(f"object_{3 * i + j}", "4.obj", (0.1 * i, 0.3 + 0.2 * j, 0.5),
                         (centre_xy[0] + (i - 1) * step, centre_xy[1] + (j - 1) * step, cube_m / 2), np.eye(3))
            for i in range(3) for j in range(3)]
