"""Forced primitives on a flush 3 x 3 grid of 5 cm cubes (4.obj, 1 mm gaps), with the executor's
contact guards off and on, in one run: what a grasp whose finger lands on a neighbour does to the
pack (largest raw flange force of the step, largest move of an object still in the workspace).

    .venv/bin/python scripts/guarded_pack_grasps.py     # prints a Markdown table (docs/results.md)
"""
import dataclasses
import math

import numpy as np

from vpg_bringup.inprocess.cell import InProcessCell
from vpg_executor.sim_motion import SimCellBackend
from vpg_sim_bridge.packed_scenes import flush_cube_grid
from vpg_sim_bridge.scenes import ScenePlan

CUBE_M, GAP_M, CENTRE = 0.0501, 0.001, (-0.5, 0.0)
# (what, tool x/y in base_link, rotation index of 16, primitive: 0 push, 1 grasp)
CASES = [("grasp centre cube, 45 deg", (-0.5, 0.0), 2, 1),
         ("grasp centre cube, 0 deg", (-0.5, 0.0), 0, 1),
         ("grasp edge cube, 90 deg", (-0.5 - CUBE_M - GAP_M, 0.0), 4, 1),
         ("push into the grid", (-0.5 - 1.5 * CUBE_M - 0.035, 0.0), 0, 0)]


def grid_plan() -> ScenePlan:
    return ScenePlan(tuple(flush_cube_grid(CENTRE, CUBE_M, GAP_M)), False, "flush 3 x 3 cube grid")


@dataclasses.dataclass
class Choice:
    primitive: int
    row: int
    col: int
    rotation: int
    explored: bool = False
    q_value: float = 0.0
    grasp_depth_m: float = 0.0

    @property
    def angle_rad(self) -> float:
        return self.rotation * 2 * math.pi / 16


def main() -> None:
    print("| guards | primitive | held | stopped on contact | largest flange force N | largest object move mm |")
    print("|---|---|---|---|---:|---:|")
    for guarded in (False, True):
        with InProcessCell(restart_clock=True, record_trace=True) as cell:
            if not guarded:
                cell.executor = dataclasses.replace(cell.executor, contact_force_limit_n=0.0, push_force_limit_n=0.0)
                cell.backend = SimCellBackend(cell.sim, cell.executor, on_sample=cell._on_sample)
            ws, res = cell.config.workspace, cell.config.heightmap_resolution
            for label, (x, y), rotation, primitive in CASES:
                cell.sim.build_scene(grid_plan(), restart_clock=True)
                cell._latest = None
                before = {s.name: s.position.copy() for s in cell.sim.object_states()}
                row, col = int(round((y - ws.y_min) / res)), int(round((x - ws.x_min) / res))
                step = cell.step(Choice(primitive, row, col, rotation))
                moved = max(np.linalg.norm(s.position - before[s.name]) for s in cell.sim.object_states()
                            if s.in_workspace)
                peak = max(s.force_n for s in step.trace)
                stopped = step.score.contact_stop if step.score else f"no; {step.message[:70]}"
                print(f"| {'on' if guarded else 'off'} | {label} | {step.grasp_success} | {stopped} | {peak:.0f} | "
                      f"{moved * 1000:.1f} |", flush=True)


if __name__ == "__main__":
    main()
