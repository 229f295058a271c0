"""Where a grasp across the outer corner of a flush pack holds, for several pad frictions.

The corner cube of a flush 3 x 3 grid of 5 cm cubes (4.obj, 1 mm gaps; scripts/guarded_pack_grasps.py)
is grasped with the jaws closing across its outward diagonal (rotation 6 of 16, 135 degrees), the
tool moved out from the cube's centre along that diagonal by ``s`` mm and sideways by ``t`` mm.
Near ``s`` = 0 a pad lands on a neighbour and the guarded descent stops. Further out the pads close
on the cube's two far vertical edges (a pinch across the diagonal), and further still the pads
press the cube's two outer faces at 45 degrees, a wedge that holds only with friction of at least
tan 45 = 1. Each grasp runs in a freshly built scene, guards on, as the executor runs it.

    .venv/bin/python scripts/corner_pinch_window.py                  # 1.5 and 0.8, prints Markdown
    .venv/bin/python scripts/corner_pinch_window.py --frictions 0.8 --along 10:20:1
"""
import argparse
import math

import numpy as np

from guarded_pack_grasps import CUBE_M, GAP_M, grid_plan
from vpg_bringup.inprocess.cell import InProcessCell
from vpg_executor.step import PrimitiveRequest
from vpg_perception.task import Primitive
from vpg_sim_bridge.cell import PhysicsSettings

ROTATION = 6  # 135 degrees: the jaws close along (1, -1), across the corner cube's outward diagonal


def mm_range(text: str) -> list[float]:
    start, stop, step = (float(v) for v in text.split(":"))
    return list(np.arange(start, stop + step / 2, step))


def outcome(cell: InProcessCell, x: float, y: float) -> str:
    """'held', 'stopped' (the descent touched something) or 'slipped' (closed, nothing held)."""
    ws, res = cell.config.workspace, cell.config.heightmap_resolution
    cell.sim.build_scene(grid_plan(), restart_clock=True)
    cell._latest = None
    row, col = int(round((y - ws.y_min) / res)), int(round((x - ws.x_min) / res))
    step = cell.step(PrimitiveRequest(Primitive.GRASP, row, col, ROTATION, ROTATION * 2 * math.pi / 16, xy_m=(x, y)))
    if step.grasp_success:
        return "held"
    return "stopped" if step.score is not None and step.score.contact_stop else "slipped"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frictions", default="1.5,0.8", help="pad frictions to compare (comma-separated)")
    parser.add_argument("--along", default="8:34:2", help="s, mm out along the diagonal: start:stop:step")
    parser.add_argument("--across", default="-4,-2,0,2,4", help="t, mm sideways (comma-separated)")
    args = parser.parse_args()
    step_m = CUBE_M + GAP_M
    centre = np.array([-0.5 - step_m, -step_m])            # the corner cube (i = 0, j = 0)
    outward = np.array([-1.0, -1.0]) / math.sqrt(2)
    sideways = np.array([1.0, -1.0]) / math.sqrt(2)
    along, across = mm_range(args.along), [float(v) for v in args.across.split(",")]
    print("| pad friction | s mm | " + " | ".join(f"t {t:+.0f}" for t in across) + " |")
    print("|---:|---:|" + "---|" * len(across))
    for friction in (float(v) for v in args.frictions.split(",")):
        with InProcessCell(restart_clock=True, physics=PhysicsSettings(pad_friction=friction)) as cell:
            held = []
            for s in along:
                row = []
                for t in across:
                    x, y = centre + outward * s / 1000 + sideways * t / 1000
                    row.append(outcome(cell, float(x), float(y)))
                    if row[-1] == "held":
                        held.append(s)
                print(f"| {friction:g} | {s:.0f} | " + " | ".join(row) + " |", flush=True)
            span = f"{min(held):.0f}-{max(held):.0f} mm" if held else "nowhere"
            print(f"| {friction:g} | held at s = {span} | " + " | " * (len(across) - 1) + " |", flush=True)


if __name__ == "__main__":
    main()
