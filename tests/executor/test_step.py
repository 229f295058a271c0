"""The one step (vpg_executor.step) on the real PyBullet cell: where the tool goes, a refused
primitive that recovers and scores nothing, a cancelled one, and a scored grasp. executor_node's
StepRunner and the in-process cell both run exactly this function."""
import math

import numpy as np
import pytest

pytest.importorskip("pybullet")
from vpg_perception.cell_config import find_config_dir, load_cell_config, read_node_parameters  # noqa: E402
from vpg_perception.heightmap import HeightmapData  # noqa: E402
from vpg_perception.task import Primitive  # noqa: E402
from vpg_sim_bridge.cell import SimCell  # noqa: E402

from vpg_executor.config import ExecutorConfig  # noqa: E402
from vpg_executor.motion import Arm  # noqa: E402
from vpg_executor.sim_motion import SimCellBackend  # noqa: E402
from vpg_executor.step import PrimitiveRequest, execute_step, target_of  # noqa: E402

CONFIG_PATH = find_config_dir() / "sim_cell.yaml"
CELL = load_cell_config(CONFIG_PATH)
EXECUTOR = ExecutorConfig.from_parameters(read_node_parameters(CONFIG_PATH, "executor_node"))
ROWS, COLS = CELL.grid_shape


def heightmap(height: np.ndarray, stamp_ns: int = 1) -> HeightmapData:
    return HeightmapData(np.zeros((*height.shape, 3), np.uint8), height.astype(np.float32), CELL.heightmap_resolution,
                         CELL.workspace, stamp_ns)


@pytest.fixture(scope="module")
def sim():
    cell = SimCell(CELL)
    yield cell
    cell.close()


def test_target_is_the_cell_centre_or_the_given_pose_over_the_local_top():
    height = np.zeros((ROWS, COLS), np.float32)
    height[100, 120] = 0.05
    request = PrimitiveRequest(Primitive.GRASP, 100, 120, 0, 0.0)
    x, y, top = target_of(request, height, CELL, EXECUTOR)
    assert (x, y) == pytest.approx(CELL.workspace.pixel_to_xy(100, 120, CELL.heightmap_resolution))
    assert top == pytest.approx(0.05 + CELL.workspace.z_min)
    posed = PrimitiveRequest(Primitive.GRASP, 100, 120, 0, 0.0, xy_m=(-0.5, 0.01))
    assert target_of(posed, height, CELL, EXECUTOR)[:2] == (-0.5, 0.01)


@pytest.mark.slow
def test_a_refused_primitive_recovers_scores_nothing_and_observes_nothing(sim):
    sim.reset_scene(0, None, 0)
    observed = []
    # 0.3 m above the table: the approach height on top of it breaks max_tcp_height_m.
    tower = np.full((ROWS, COLS), 0.3, np.float32)
    result = execute_step(Arm(SimCellBackend(sim, EXECUTOR), CELL, EXECUTOR), CELL, EXECUTOR,
                          PrimitiveRequest(Primitive.PUSH, 112, 112, 0, 0.0), heightmap(tower),
                          lambda: observed.append(1))
    assert not result.ok and result.recovered and not result.cancelled
    assert result.message.startswith("push failed:")
    assert result.score is None and result.reward == 0.0 and not result.change_detected
    assert observed == []


@pytest.mark.slow
def test_a_cancelled_primitive_is_reported_not_raised(sim):
    sim.reset_scene(0, None, 0)
    arm = Arm(SimCellBackend(sim, EXECUTOR), CELL, EXECUTOR, should_stop=lambda: True)
    result = execute_step(arm, CELL, EXECUTOR, PrimitiveRequest(Primitive.GRASP, 112, 112, 0, 0.0),
                          heightmap(np.zeros((ROWS, COLS))), lambda: None)
    assert result.cancelled and not result.ok and result.score is None


@pytest.mark.slow
def test_a_grasp_on_a_lone_cube_scores_the_papers_reward(sim, tmp_path):
    case = tmp_path / "cube.txt"
    case.write_text("4.obj 0.35 0.63 0.31 -0.5 0.0 0.026 0 0 0\n")
    assert sim.reset_scene(test_case=str(case)) == 1
    row, col = CELL.workspace.xy_to_pixel(-0.5, 0.0, CELL.heightmap_resolution)
    height = np.zeros((ROWS, COLS), np.float32)
    height[row - 12:row + 13, col - 12:col + 13] = 0.05
    empty = heightmap(np.zeros((ROWS, COLS)), stamp_ns=2_000_000_000)
    result = execute_step(Arm(SimCellBackend(sim, EXECUTOR), CELL, EXECUTOR), CELL, EXECUTOR,
                          PrimitiveRequest(Primitive.GRASP, row, col, 4, math.pi / 2), heightmap(height),
                          lambda: empty)
    assert result.ok, result.message
    assert result.grasp_success and result.reward == 1.0 and result.change_detected
    assert result.score.heightmap_after_stamp_s == pytest.approx(2.0)
    assert result.gripper_width_m > EXECUTOR.grasp_success_min_width_m


@pytest.mark.slow
def test_a_refused_request_moves_nothing(sim):
    # The shared step checks first, so the in-process path refuses what the graph refuses.
    sim.reset_scene(0, None, 0)
    backend = SimCellBackend(sim, EXECUTOR)
    joints = backend.joint_positions()
    observed = []
    result = execute_step(Arm(backend, CELL, EXECUTOR), CELL, EXECUTOR,
                          PrimitiveRequest(Primitive.GRASP, 112, 112, 99, 0.0), heightmap(np.zeros((ROWS, COLS))),
                          lambda: observed.append(1))
    assert not result.ok and not result.cancelled and result.score is None and observed == []
    assert result.message.startswith("refused: rotation_index 99 is outside 0..15")
    assert backend.executed == [] and np.array_equal(backend.joint_positions(), joints)


@pytest.mark.slow
def test_a_cancelled_primitive_goes_home_out_of_the_camera_view(sim):
    sim.reset_scene(0, None, 0)
    phases, polls = [], []

    def cancel_in_the_descent():
        # Polled every control period (8 ms of simulated time) while a motion runs: stop 0.2 s
        # into the descent, below the safe height.
        if phases[-1:] == ["descend"]:
            polls.append(1)
        return len(polls) > 25

    arm = Arm(SimCellBackend(sim, EXECUTOR), CELL, EXECUTOR, on_phase=phases.append,
              should_stop=cancel_in_the_descent)
    result = execute_step(arm, CELL, EXECUTOR, PrimitiveRequest(Primitive.GRASP, 112, 112, 0, 0.0),
                          heightmap(np.zeros((ROWS, COLS))), lambda: None)
    assert result.cancelled and result.recovered and not result.ok, result.message
    assert result.message == "grasp cancelled during descend; arm stopped, then sent home"
    assert [m.label for m in arm.history] == ["approach", "recover_lift", "home"]
    assert np.abs(np.asarray(sim.joint_positions()) - EXECUTOR.home).max() < EXECUTOR.goal_tolerance_rad
