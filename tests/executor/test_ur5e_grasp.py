"""Issue 16's check: a UR5e set-up (ur_type ur5e: the simulated arm and the executor's kinematics
both the UR5e's) grasps a lone cube 10/10 in the simulated cell, driven in-process."""
import dataclasses
import math

import numpy as np
import pytest

pytest.importorskip("pybullet")
from vpg_bringup.inprocess.cell import InProcessCell  # noqa: E402
from vpg_executor.step import PrimitiveRequest  # noqa: E402
from vpg_perception.cell_config import load_cell_config  # noqa: E402
from vpg_perception.task import Primitive  # noqa: E402

CUBE_HALF_M = 0.025
ROTATIONS = 16
# (x, y, cube yaw as a rotation index): across the workspace, corners included.
PLACEMENTS = [(-0.5, 0.0, 0), (-0.35, 0.15, 2), (-0.65, -0.15, 5), (-0.4, -0.12, 7), (-0.6, 0.12, 3),
              (-0.32, -0.18, 1), (-0.68, 0.18, 6), (-0.45, 0.05, 4), (-0.55, -0.05, 9), (-0.5, 0.18, 12)]


@pytest.mark.slow
def test_ur5e_grasps_a_lone_cube_10_of_10(tmp_path):
    config = dataclasses.replace(load_cell_config(), ur_type="ur5e")
    outcomes = []
    with InProcessCell(config, restart_clock=True) as cell:
        assert cell.sim.robot_model.name == "ur5e"
        for i, (x, y, rotation) in enumerate(PLACEMENTS):
            yaw = rotation * 2 * math.pi / ROTATIONS
            case = tmp_path / f"lone_cube_{i}.txt"
            case.write_text(f"4.obj 0.35 0.63 0.31 {x} {y} {CUBE_HALF_M + 0.001} 0 0 {yaw}\n")
            assert cell.reset(test_case=str(case)) == 1
            rows, cols = np.nonzero(cell.observe().height > 0.01)
            step = cell.step(PrimitiveRequest(Primitive.GRASP, int(round(rows.mean())), int(round(cols.mean())),
                                              rotation, yaw))
            outcomes.append((x, y, rotation, step.ok, step.grasp_success, step.objects_left, step.message))
    failures = [o for o in outcomes if not (o[3] and o[4] and o[5] == 0)]
    assert not failures, f"{len(outcomes) - len(failures)}/10 grasped; failed: {failures}"
