"""Which objects of a scene a top-down grasp can start on: the question a packed scene poses.

A grasp starts when both open finger pads reach fingertip depth without landing on anything. On the
heightmap the policy sees, that is the policy's own finger check (``vpg_policy.grasp_check``: the
cells within a pad's thickness outside the opening must not be above the fingertips), taken here
for every cell of an object's visible top and each of the policy's 16 grasp yaws. An object with no
such grasp cannot be picked until a push has made room beside it.

Per object, ``ObjectGrasps`` counts the (cell, yaw) grasps that start, and says whether one of those
the policy's whole single-object check (``grasp_may_take_two``, with colours) also clears. Ground
truth (the object poses) only says which cells are whose; every judgement is on the heightmap.
``python -m vpg_bringup.packed_analysis`` prints the tables of docs/packed_scenes.md.
"""
from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
from typing import Iterable, Sequence

import numpy as np

from vpg_perception.cell_config import Workspace

NUM_ROTATIONS = 16  # the policy's grasp yaws, i * 2 pi / 16


@dataclasses.dataclass(frozen=True)
class ObjectGrasps:
    """One object's top-down grasps on a heightmap: ``cells`` of its top seen from above, ``tried``
    (cell, yaw) grasps, ``startable`` ones with both finger pads free at fingertip depth, and
    ``single`` startable ones the policy's single-object check also clears."""

    name: str
    mesh: str
    cells: int
    tried: int
    startable: int
    single: int

    @property
    def can_start(self) -> bool:
        return self.startable > 0

    def as_dict(self) -> dict:
        return {**dataclasses.asdict(self), "can_start": self.can_start}


def policy_jaw():
    """The jaw of the policy's single-object check, as policy_node builds it from the cell and
    policy configuration (config/sim_cell.yaml's gripper, config/policy.yaml)."""
    from vpg_bringup.policy_settings import make_policy_config
    from vpg_policy.grasp_check import JawGeometry
    c = make_policy_config("vpg", 0)
    return JawGeometry(c.jaw_opening_m, c.jaw_pad_width_m, c.jaw_grasp_depth_m, colour_tolerance=c.jaw_colour_tolerance)


def visible_cells(states, meshes: dict, workspace: Workspace, resolution_m: float,
                  min_height_m: float = 0.005) -> dict[str, np.ndarray]:
    """{object name: HxW bool} of the heightmap cells where that object is the top surface (ground
    truth rasterised: ``states`` with .name, .mesh, .position, .quaternion_xyzw)."""
    from vpg_sim_bridge.ground_truth import rasterise_mesh
    shape = workspace.grid_shape(resolution_m)
    own = {}
    for state in states:
        height = np.zeros(shape)
        rasterise_mesh(height, meshes[state.mesh], state.position, state.quaternion_xyzw, workspace, resolution_m)
        own[state.name] = height
    if not own:
        return {}
    top = np.max(np.stack(list(own.values())), axis=0)
    return {name: (h >= top - 1e-6) & (h > min_height_m) for name, h in own.items()}


@functools.lru_cache(maxsize=8)
def finger_cells(shape: tuple[int, int], resolution_m: float, jaw, num_rotations: int = NUM_ROTATIONS
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Where ``grasp_check`` looks for the fingers: ``(rows, cols)``, each ``[rotation, cell, K]``
    int, the map row (for a grasp in that row) and map column (for a grasp in that column) of the K
    cells under the two pads, -1 where off the map (read as 0 there).

    Taken from ``grasp_check.jaw_patch`` itself, made to read a map of cell indices, so this is the
    policy's layout, not a copy of it: the jaw opened by both pads (``finger_m`` each), the first and
    last ``finger_m`` of it along the closing line. The layout is a turned grid of offsets laid on the
    grasp cell, so its rows depend on the grasp's row alone and its columns on its column alone: one
    pass along a middle column gives every row, one along a middle row every column.
    """
    from vpg_policy.grasp_check import jaw_patch
    from vpg_policy.rotation import rotation_angles
    rows_n, cols_n = shape
    outer = dataclasses.replace(jaw, opening_m=jaw.opening_m + 2.0 * jaw.finger_m)
    reach = max(1, int(round(jaw.finger_m / resolution_m)))
    index = np.arange(1, rows_n * cols_n + 1, dtype=np.float64).reshape(shape)  # 0 = off the map

    def fingers(row: int, col: int, angle: float) -> np.ndarray:
        patch = jaw_patch(index, row, col, angle, resolution_m, outer)
        return np.concatenate((patch[:reach], patch[-reach:])).astype(np.int64).ravel() - 1

    angles = rotation_angles(num_rotations)
    by_row = np.stack([np.stack([fingers(r, cols_n // 2, a) for r in range(rows_n)]) for a in angles])
    by_col = np.stack([np.stack([fingers(rows_n // 2, c, a) for c in range(cols_n)]) for a in angles])
    return (np.where(by_row >= 0, by_row // cols_n, -1), np.where(by_col >= 0, by_col % cols_n, -1))


def grasps_on(cells: np.ndarray, height_hm: np.ndarray, color_hm: np.ndarray | None, resolution_m: float,
              jaw, local_top_radius_m: float = 0.01, num_rotations: int = NUM_ROTATIONS) -> tuple[int, int, bool]:
    """(tried, startable, single) over every True cell of ``cells`` and ``num_rotations`` yaws:
    grasps tried, grasps that start, and whether one of those also passes the policy's single-object
    check (``grasp_may_take_two`` False, with ``color_hm``).

    The fingertips go ``jaw.depth_m`` below the local top (the executor's: the highest cell within
    ``local_top_radius_m``), never below the table, as ``grasp_check`` places them; a pad lands on
    something when a cell under it (within ``jaw.finger_m`` outside the opening: ``finger_cells``)
    is more than ``jaw.contact_m`` above them, as ``grasp_may_take_two`` finds (cells off the map
    read 0, as there).
    """
    from vpg_executor.primitives import local_top
    from vpg_policy.grasp_check import grasp_may_take_two
    from vpg_policy.rotation import rotation_angles
    heights = np.nan_to_num(np.asarray(height_hm, dtype=np.float64))
    radius = max(0, int(round(local_top_radius_m / resolution_m)))
    rows, cols = np.nonzero(cells)
    if rows.size == 0:
        return 0, 0, False
    tops = np.array([local_top(heights, int(r), int(c), radius) for r, c in zip(rows, cols)])
    limit = np.maximum(tops - jaw.depth_m, 0.0) + jaw.contact_m
    finger_rows, finger_cols = finger_cells(heights.shape, float(resolution_m), jaw, num_rotations)
    startable = []  # (cell index, angle) of grasps that start
    for k, angle in enumerate(rotation_angles(num_rotations)):
        r, c = finger_rows[k][rows], finger_cols[k][cols]
        under = np.where((r >= 0) & (c >= 0), heights[np.maximum(r, 0), np.maximum(c, 0)], 0.0)
        free = ~(under > limit[:, None]).any(axis=1)
        startable += [(int(i), angle) for i in np.flatnonzero(free)]
    single = any(not grasp_may_take_two(heights, int(rows[i]), int(cols[i]), angle, resolution_m, jaw, float(tops[i]),
                                        color_hm) for i, angle in startable)
    return rows.size * num_rotations, len(startable), single


def analyse(states, heightmap, meshes: dict, jaw, local_top_radius_m: float = 0.01) -> list[ObjectGrasps]:
    """``ObjectGrasps`` for each object in the workspace of ``states`` (SimCell.object_states()) on
    ``heightmap`` (a HeightmapData: .height, .color, .resolution, .workspace)."""
    states = [s for s in states if s.in_workspace]
    cells = visible_cells(states, meshes, heightmap.workspace, heightmap.resolution)
    out = []
    for state in states:
        tried, startable, single = grasps_on(cells[state.name], heightmap.height, heightmap.color,
                                             heightmap.resolution, jaw, local_top_radius_m)
        out.append(ObjectGrasps(state.name, state.mesh, int(cells[state.name].sum()), tried, startable, single))
    return out


def analyse_request(cell, test_case: str, seed: int, jaw=None) -> list[ObjectGrasps]:
    """Reset an ``InProcessCell`` to ``test_case`` (as ``Cell.reset`` takes it) and ``seed``, and
    analyse the heightmap the policy would get (``cell.observe()``)."""
    from vpg_sim_bridge.objects import MESH_NAMES
    jaw = jaw or policy_jaw()
    cell.reset(0, test_case, seed)
    meshes = {m: cell.sim.object_asset(m).triangles for m in MESH_NAMES}
    return analyse(cell.sim.object_states(), cell.observe(), meshes, jaw, cell.executor.local_top_radius_m)


def _scene_line(label: str, objects: Sequence[ObjectGrasps]) -> str:
    can = [o for o in objects if o.can_start]
    single = [o for o in objects if o.single]
    detail = ", ".join(f"{o.name} ({o.mesh}) {o.startable}/{o.tried}" + ("" if o.single else " (none single)")
                       for o in can)
    return (f"| {label} | {len(objects)} | {len(can)} | {len(single)} | "
            f"{'**none**' if not can else detail} |")


def family_rows(results: dict[str, list[list[ObjectGrasps]]]) -> list[str]:
    lines = ["| family | scenes | objects | scenes with no startable grasp | objects with a startable grasp | "
             "objects with a startable single-object grasp |", "|---|---:|---:|---:|---:|---:|"]
    for family, scenes in results.items():
        objects = [o for scene in scenes for o in scene]
        none = sum(1 for scene in scenes if not any(o.can_start for o in scene))
        lines.append(f"| {family} | {len(scenes)} | {len(objects)} | {none} | "
                     f"{sum(o.can_start for o in objects)} | {sum(o.single for o in objects)} |")
    return lines


def main(argv: Iterable[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m vpg_bringup.packed_analysis", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=10, help="generated scenes per family: seeds 0..N-1")
    parser.add_argument("--json", type=str, help="also write every object's counts to this JSON file")
    args = parser.parse_args(list(argv) if argv is not None else None)
    from vpg_bringup.inprocess.cell import InProcessCell
    from vpg_sim_bridge.packed_scenes import FAMILIES
    from vpg_sim_bridge.test_cases import packed_test_cases
    jaw = policy_jaw()
    generated: dict[str, list[list[ObjectGrasps]]] = {}
    shipped: dict[str, list[ObjectGrasps]] = {}
    with InProcessCell(restart_clock=True) as cell:
        for family in FAMILIES:
            for seed in range(args.seeds):
                generated.setdefault(family, []).append(analyse_request(cell, f"packed:{family}", seed, jaw))
                print(f"packed:{family} seed {seed} done", file=sys.stderr, flush=True)
        for path in packed_test_cases():
            shipped[path.name] = analyse_request(cell, path.name, 0, jaw)
    print(f"Generated packs (seeds 0..{args.seeds - 1} per family):\n")
    print("\n".join(family_rows(generated)))
    print("\nShipped packed cases (seed 0, as written):\n")
    print("| file | objects | with a startable grasp | with a startable single-object grasp | "
          "startable grasps per object (of cell x yaw tried) |\n|---|---:|---:|---:|---|")
    for name, objects in shipped.items():
        print(_scene_line(name, objects))
    print("\nGenerated scenes one by one:\n")
    print("| scene | objects | with a startable grasp | with a startable single-object grasp | "
          "startable grasps per object |\n|---|---:|---:|---:|---|")
    for family, scenes in generated.items():
        for seed, objects in enumerate(scenes):
            print(_scene_line(f"packed:{family} seed {seed}", objects))
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"generated": {f: [[o.as_dict() for o in s] for s in scenes] for f, scenes in generated.items()},
                       "shipped": {n: [o.as_dict() for o in objs] for n, objs in shipped.items()}}, handle, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
