"""A grasp whose pads press two outer faces of a packed block at 45 degrees (a wedge across its
corner) must slip at the cell's pad friction, as it does on a real gripper: it needs friction of at
least tan 45 = 1. With the old, too-grippy pads (1.5) the same grasp held, and packs never needed a push."""
import math

import numpy as np
import pytest

from vpg_bringup.inprocess.cell import InProcessCell
from vpg_executor.step import PrimitiveRequest
from vpg_perception.task import Primitive
from vpg_sim_bridge.cell import PhysicsSettings
from vpg_sim_bridge.packed_scenes import flush_cube_grid
from vpg_sim_bridge.scenes import ScenePlan

CUBE_M, GAP_M, CENTRE = 0.0501, 0.001, (-0.5, 0.0)
ROTATION = 6  # jaws close along (1, -1): across the outward diagonal of the grid's (-x, -y) corner cube


def flush_grid() -> ScenePlan:
    return ScenePlan(tuple(flush_cube_grid(CENTRE, CUBE_M, GAP_M)), False, "flush 3 x 3 cube grid")


def wedge_grasp(cell: InProcessCell, out_mm: float = 26.0) -> tuple[bool, bool]:
    """Grasp the corner cube with the tool ``out_mm`` out along its diagonal: (held, stopped on contact)."""
    step_m = CUBE_M + GAP_M
    x, y = np.array([CENTRE[0] - step_m, CENTRE[1] - step_m]) + np.array([-1.0, -1.0]) / math.sqrt(2) * out_mm / 1000
    ws, res = cell.config.workspace, cell.config.heightmap_resolution
    cell.sim.build_scene(flush_grid(), restart_clock=True)
    cell._latest = None
    row, col = int(round((y - ws.y_min) / res)), int(round((x - ws.x_min) / res))
    step = cell.step(PrimitiveRequest(Primitive.GRASP, row, col, ROTATION, ROTATION * 2 * math.pi / 16,
                                      xy_m=(float(x), float(y))))
    assert step.ok, step.message
    return step.grasp_success, bool(step.score.contact_stop)


@pytest.mark.slow
def test_a_wedge_pinch_across_a_packed_corner_slips_at_the_cell_friction_and_held_when_pads_were_grippier():
    with InProcessCell(restart_clock=True) as cell:
        assert cell.sim.physics.pad_friction < 1.0
        held, stopped = wedge_grasp(cell)
        assert not stopped, "the pads reached depth without touching a neighbour: the jaws closed"
        assert not held
    with InProcessCell(restart_clock=True, physics=PhysicsSettings(pad_friction=1.5)) as cell:
        held, stopped = wedge_grasp(cell)
        assert held and not stopped
