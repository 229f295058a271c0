"""Contact the way a real cell feels it: the simulated flange wrench follows the contacts, and a
grasp descent guarded by it stops on a neighbour instead of shoving the pack apart (issue 14)."""
import math

import numpy as np
import pytest

pytest.importorskip("pybullet")
from vpg_sim_bridge.contacts import force_magnitude  # noqa: E402
from vpg_sim_bridge.scenes import ScenePlan  # noqa: E402
from vpg_sim_bridge.test_cases import PlacedObject  # noqa: E402

from vpg_executor.force_guard import ForceGuard  # noqa: E402
from vpg_executor.kinematics import UR5Kinematics  # noqa: E402

CUBE_M = 0.0501  # 4.obj's side


def test_the_guard_trips_on_the_filtered_force_not_one_spike():
    guard = ForceGuard(5.0, window=3)
    assert not guard.update([0, 0, 12.0, 0, 0, 0])  # one spike at the start: mean 12 / 3
    guard = ForceGuard(5.0, window=3)
    for f in (0.0, 0.0, 12.0):
        tripped = guard.update([0, 0, f, 0, 0, 0])
    assert not tripped and guard.filtered_n == pytest.approx(4.0)
    assert guard.update([0, 9.0, 0, 0, 0, 0]) and guard.tripped and guard.max_force_n == pytest.approx(7.0)
    watch = ForceGuard(None)
    assert not any(watch.update([0, 0, f, 0, 0, 0]) for f in (100.0, 200.0, 300.0))
    assert watch.max_force_n == pytest.approx(200.0)  # the mean of the last three
    with pytest.raises(ValueError, match="not finite"):
        watch.update([math.nan, 0, 0, 0, 0, 0])


def grid(rows=3, cols=3, gap_m=0.001, centre=(-0.5, 0.0)):
    """Cubes resting flush on the table, ``gap_m`` apart: no finger fits between them."""
    objects = []
    for i in range(rows):
        for j in range(cols):
            x = centre[0] + (i - (rows - 1) / 2) * (CUBE_M + gap_m)
            y = centre[1] + (j - (cols - 1) / 2) * (CUBE_M + gap_m)
            objects.append(PlacedObject(f"object_{len(objects)}", "4.obj", (0.2 + 0.08 * i, 0.3 + 0.2 * j, 0.5),
                                        (x, y, CUBE_M / 2), np.eye(3)))
    return ScenePlan(tuple(objects), False, f"{rows} x {cols} cube grid")


class Choice:
    """An agent's decision, as the in-process cell takes it."""

    def __init__(self, primitive, row, col, rotation):
        self.primitive, self.row, self.col, self.rotation = primitive, row, col, rotation
        self.angle_rad = rotation * 2 * math.pi / 16
        self.explored, self.q_value, self.grasp_depth_m = False, 0.0, 0.0


@pytest.fixture(scope="module")
def cell():
    from vpg_bringup.inprocess.cell import InProcessCell
    with InProcessCell(restart_clock=True, record_trace=True) as cell:
        yield cell


def build(cell, plan):
    cell.sim.build_scene(plan, restart_clock=True)
    cell._latest = None
    return {s.name: s.position.copy() for s in cell.sim.object_states()}


def pixel(cell, x, y):
    ws, res = cell.config.workspace, cell.config.heightmap_resolution
    return int(round((y - ws.y_min) / res)), int(round((x - ws.x_min) / res))


def moved_mm(cell, before):
    return max(1000 * np.linalg.norm(s.position - before[s.name]) for s in cell.sim.object_states())


def test_a_press_on_the_table_reads_the_table_reaction_at_the_flange(cell):
    sim = cell.sim
    build(cell, ScenePlan((), False, "empty"))
    assert force_magnitude(sim.wrench()) < 1e-6 and sim.contacts() == []
    kinematics = UR5Kinematics(sim.config.tool_length, tuple(cell.executor.joint_position_limits),
                               sim.config.table_height + cell.executor.min_link_height_m, elbow_up=True)
    # Fingertips reach 5 mm past the TCP: a TCP target 1 mm above the table presses them 4 mm in.
    q = kinematics.solve_top_down(np.array([-0.4, 0.1, sim.config.table_height + 0.001]), 0.0, sim.joint_positions())
    sim.follow_trajectory([2.0], q[None, :], settle_s=0.5)
    contacts = sim.contacts()
    assert {c.body_name for c in contacts} == {"table"}
    assert {c.robot_link for c in contacts} <= {"finger_left", "finger_right"}
    pressed = sum(c.normal_force_n for c in contacts)
    assert pressed > 20.0
    wrench = sim.wrench()
    position, quaternion = sim.tool0_pose()
    rotation = np.asarray(sim.bullet.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
    force_world = rotation @ wrench[:3]
    # The table pushes the tool up with the summed normal force; friction adds a sideways part
    # inside the friction cone (pads 1.5 x table 0.5, combined by product).
    assert force_world[2] == pytest.approx(pressed, rel=0.02)
    assert np.hypot(*force_world[:2]) <= 0.75 * pressed * 1.01
    # Pressed at the fingertips, tool_length + 5 mm below the flange on the tool axis: the torque
    # has no part along that axis beyond the fingers' offset across it (the jaw half-opening).
    torque = wrench[3:]
    assert abs(torque[2]) <= 0.06 * np.linalg.norm(force_world)


def test_a_guarded_grasp_descent_stops_on_a_neighbour_and_lifts_off(cell):
    before = build(cell, grid())
    row, col = pixel(cell, -0.5, 0.0)
    limit = cell.executor.contact_force_limit_n
    for rotation in (0, 2):  # closing along x, and at 45 degrees onto the corner cubes
        step = cell.step(Choice(1, row, col, rotation))
        assert step.ok, step.message
        assert step.score.contact_stop and not step.grasp_success and step.reward == 0.0
        assert step.objects_left == 9
        assert moved_mm(cell, before) < 2.0
        # Ground truth: the fingers touched neighbours, above the limit for at most one control period.
        descending = [s for s in step.trace if s.phase == "descend"]
        touched = {c.body_name for s in descending for c in s.contacts if c.normal_force_n > limit}
        assert touched and touched <= set(before) - {"object_4"}
        for body in touched:
            above = [s for s in descending if any(c.body_name == body and c.normal_force_n > limit for c in s.contacts)]
            assert len(above) <= 1, f"{body} pressed past {limit} N for {len(above)} control periods"
        assert not any(s.phase == "close" for s in step.trace), "a finger on a neighbour must not close"


def test_a_grasp_with_room_for_the_fingers_is_not_stopped(cell):
    before = build(cell, grid(1, 1, centre=(-0.45, 0.05)))
    step = cell.step(Choice(1, *pixel(cell, -0.45, 0.05), 0))
    assert step.ok and step.grasp_success and not step.score.contact_stop, step.message
    assert step.objects_left == 0 and set(before) == {"object_0"}
    assert step.score.max_force_n < cell.executor.push_force_limit_n
    # At the top of the lift the flange carries the cube's weight (the squeeze cancels out).
    held = [s.force_n for s in step.trace if s.phase == "lift"][-3:]
    weight = cell.sim.object_asset("4.obj").mass_kg * 9.81
    assert np.median(held) == pytest.approx(weight, rel=0.1)


def test_a_push_into_a_pack_moves_it_within_the_push_limit(cell):
    before = build(cell, grid())
    # Start 2 cm outside the grid's -x face, push along +x into it.
    row, col = pixel(cell, -0.5 - 1.5 * CUBE_M - 0.02, 0.0)
    step = cell.step(Choice(0, row, col, 0))
    assert step.ok and step.change_detected and step.reward == 0.5, step.message
    assert not step.score.contact_stop
    assert 0.0 < step.score.max_force_n < cell.executor.push_force_limit_n
    assert moved_mm(cell, before) > 20.0
