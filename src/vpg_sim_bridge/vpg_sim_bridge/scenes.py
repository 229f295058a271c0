"""Random-drop scene descriptions (pure NumPy): what the original VPG simulation drops, seeded.

Like upstream ``add_objects``: a random mesh per object, colour ``i % 10`` of the palette, x and y
uniform inside the workspace shrunk by ``margin_m`` on every side, z ``drop_height_m``, three random
Euler angles. The cell drops them one after another at ``interval_s`` of simulated time instead of
upstream's 2 s per object, then settles until every object is still.

``plan_scene`` checks a whole scene request (object count, seed, test-case file, packed scene) and
returns what the cell builds, so nothing in the world changes before a request is known to be good.
A request's ``test_case`` "packed" or "packed:<family>" asks for a generated packed scene
(``packed_scenes.packed_scene`` from the request's seed), placed and settled like a test case; both
backends (``InProcessCell.reset`` and sim_node's ``/sim/reset``) pass the string through to here.
"""
from __future__ import annotations

import dataclasses
import pathlib
from typing import Sequence

import numpy as np

from vpg_perception.cell_config import Workspace
from vpg_sim_bridge.objects import MESH_NAMES, UPSTREAM_COLORS
from vpg_sim_bridge.packed_scenes import FAMILIES, packed_scene
from vpg_sim_bridge.test_cases import (PlacedObject, TestCaseError, load_frame_fit, read_test_case, resolve_test_case,
                                       rot_x, rot_y, rot_z, shifted_arrangement)

# Most objects one scene may hold (random drop, or object lines of a test-case file). A 60-object drop
# resets in about 2.5 s of one core; 100000 would hold the cell for hours.
DEFAULT_MAX_OBJECTS = 60
# Seeds feed numpy's default_rng, which takes non-negative integers only.
MAX_SEED = 2**63 - 1
# A test-case object counts as on the table (placed) within this much below the workspace floor;
# lower ones are the parked objects of upstream files (fallen off, hundreds of metres down).
PARKED_BELOW_M = 0.05
# test_case of a generated packed scene: PACKED, or PACKED + ":" + a family of packed_scenes.FAMILIES.
PACKED = "packed"


def is_packed_request(test_case) -> bool:
    """Whether ``test_case`` asks for a generated packed scene ("packed" or "packed:<family>"); a
    file name such as ``packed-cube_grid-00.txt`` is a file."""
    return isinstance(test_case, str) and (test_case == PACKED or test_case.startswith(PACKED + ":"))


@dataclasses.dataclass(frozen=True)
class DropSettings:
    """How a random scene is dropped and when it counts as settled (metres, seconds, m/s, rad/s)."""

    margin_m: float = 0.1
    drop_height_m: float = 0.15
    interval_s: float = 0.05
    still_speed_m_s: float = 0.005
    still_angular_rad_s: float = 0.05
    max_settle_s: float = 3.0
    meshes: tuple[str, ...] = MESH_NAMES


def random_drop(num_objects: int, workspace: Workspace, seed: int,
                settings: DropSettings = DropSettings()) -> list[PlacedObject]:
    """``num_objects`` drop poses (base_link) drawn from ``seed``; the same seed gives the same list."""
    if num_objects < 0:
        raise ValueError(f"num_objects must be >= 0, got {num_objects}")
    rng = np.random.default_rng(seed)
    x_lo, x_hi = workspace.x_min + settings.margin_m, workspace.x_max - settings.margin_m
    y_lo, y_hi = workspace.y_min + settings.margin_m, workspace.y_max - settings.margin_m
    objects = []
    for i in range(num_objects):
        mesh = settings.meshes[int(rng.integers(len(settings.meshes)))]
        x, y = rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)
        a, b, c = rng.uniform(0.0, 2 * np.pi, size=3)
        objects.append(PlacedObject(f"object_{i}", mesh, UPSTREAM_COLORS[i % len(UPSTREAM_COLORS)],
                                    (float(x), float(y), settings.drop_height_m + workspace.z_min),
                                    rot_x(a) @ rot_y(b) @ rot_z(c)))
    return objects


@dataclasses.dataclass(frozen=True)
class ScenePlan:
    """A checked scene request: the objects to put in the cell, and how.

    ``dropped``: a random drop (objects fall one after another, then settle); else a test case,
    placed as written and settled briefly. ``description``: for replies and logs.
    """

    objects: tuple[PlacedObject, ...]
    dropped: bool
    description: str


def plan_scene(workspace: Workspace, num_objects: int, test_case: str | pathlib.Path | None, seed: int,
               settings: DropSettings = DropSettings(), max_objects: int = DEFAULT_MAX_OBJECTS,
               roots: Sequence[str | pathlib.Path] | None = None,
               frame_fit: dict[str, np.ndarray] | None = None) -> ScenePlan:
    """Check a scene request completely and return what to build; touches no world.

    ``test_case`` "packed" or "packed:<family>" (``packed_scenes.FAMILIES``): a packed scene generated
    from ``seed``, placed as generated (``num_objects`` is not used), at most ``max_objects`` of them.

    Otherwise ``test_case`` (a file or a shipped case's name; None or "" = random drop of ``num_objects``) is
    resolved as ``test_cases.resolve_test_case`` resolves it under ``roots`` (None: any file, for
    in-process callers), read and checked as ``test_cases.read_test_case`` checks it, then moved by
    ``seed`` (``shifted_arrangement``); objects off the workspace are parked (left out), objects in it
    must not float above it, and at least one must be in it. Raises ValueError (TestCaseError for a
    file) or OSError (FileNotFoundError) naming what is wrong.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) <= MAX_SEED:
        raise ValueError(f"seed must be an integer in 0..2^63-1, got {seed!r}")
    seed = int(seed)
    if isinstance(max_objects, bool) or not isinstance(max_objects, (int, np.integer)) or max_objects < 1:
        raise ValueError(f"max_objects must be an integer >= 1, got {max_objects!r}")
    if is_packed_request(test_case):
        family = test_case[len(PACKED) + 1:] if test_case != PACKED else None
        if family is not None and family not in FAMILIES:
            raise ValueError(f"test_case {test_case[:80]!r}: unknown packed-scene family {family[:40]!r}; ask for "
                             f"'{PACKED}' (family drawn from the seed) or '{PACKED}:<family>' with one of "
                             f"{', '.join(FAMILIES)}")
        objects = packed_scene(workspace, seed, family)
        if len(objects) > max_objects:
            raise ValueError(f"packed scene {test_case}, seed {seed}: {len(objects)} objects, more than "
                             f"max_objects = {max_objects}")
        return ScenePlan(tuple(objects), False, f"packed scene {test_case}, seed {seed}: {len(objects)} objects placed")
    if test_case:
        path = resolve_test_case(test_case, roots)
        fit = frame_fit if frame_fit is not None else load_frame_fit()
        written = read_test_case(path, fit, int(max_objects), shown_as=str(test_case))
        placed = []
        for obj in shifted_arrangement(written, seed):
            x, y, z = obj.position
            if not (workspace.contains_xy(x, y) and z > workspace.z_min - PARKED_BELOW_M):
                continue
            if z > workspace.z_max:
                line = int(obj.name.removeprefix("object_")) + 1
                raise TestCaseError(f"test case {test_case}, line {line}: position Z = {z:g} m is above the "
                                    f"workspace top (z_max {workspace.z_max:g} m); objects rest on the table")
            placed.append(obj)
        if not placed:
            raise TestCaseError(
                f"test case {test_case}: none of its {len(written)} objects is in the workspace (x "
                f"{workspace.x_min:g}..{workspace.x_max:g}, y {workspace.y_min:g}..{workspace.y_max:g}, z above "
                f"{workspace.z_min - PARKED_BELOW_M:g} m, base_link); objects elsewhere are parked and left out")
        parked = len(written) - len(placed)
        return ScenePlan(tuple(placed), False,
                         f"test case {test_case}, seed {seed}: {len(placed)} objects placed"
                         + (f", {parked} parked off the workspace" if parked else ""))
    if isinstance(num_objects, bool) or not isinstance(num_objects, (int, np.integer)):
        raise ValueError(f"num_objects must be an integer, got {num_objects!r}")
    if not 0 <= int(num_objects) <= max_objects:
        raise ValueError(f"num_objects must be in 0..{max_objects} (max_objects), got {num_objects}")
    objects = random_drop(int(num_objects), workspace, seed, settings)
    return ScenePlan(tuple(objects), True, f"{len(objects)} random objects, seed {seed}")
