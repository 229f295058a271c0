"""vpg_executor.step.validate_request: every field of a request is checked before anything moves,
and a refusal names the field. Pure: no arm, no ROS."""
import dataclasses
import math

import pytest

from conftest import CONFIG
from vpg_executor.config import ExecutorConfig
from vpg_executor.step import InvalidRequest, PrimitiveRequest, validate_request
from vpg_perception.cell_config import load_cell_config, read_node_parameters
from vpg_perception.task import Primitive

CELL = load_cell_config(CONFIG / "sim_cell.yaml")
EXECUTOR = ExecutorConfig.from_parameters(read_node_parameters(CONFIG / "sim_cell.yaml", "executor_node"))
ROWS, COLS = CELL.grid_shape
STEP = 2.0 * math.pi / EXECUTOR.num_rotations


def policy_request(primitive=Primitive.GRASP, row=100, col=120, rotation=3, **changes):
    """What policy_node sends: the cell centre, the top-down tool at rotation x 2 pi / 16, base."""
    angle = rotation * STEP
    x, y = CELL.workspace.pixel_to_xy(row, col, CELL.heightmap_resolution)
    request = PrimitiveRequest(primitive, row, col, rotation, angle, 0.0, (x, y), "base", 0.05,
                               (math.cos(angle / 2.0), math.sin(angle / 2.0), 0.0, 0.0))
    return dataclasses.replace(request, **changes)


@pytest.mark.parametrize("request_", [
    policy_request(),
    policy_request(Primitive.PUSH, 0, 0, 0),
    policy_request(row=ROWS - 1, col=COLS - 1, rotation=EXECUTOR.num_rotations - 1),
    # The in-process cell's form: no pose at all.
    PrimitiveRequest(Primitive.GRASP, 112, 112, 2, math.pi / 4),
    # A client that leaves the orientation at the message default, or gives the angle + 2 pi.
    policy_request(orientation_xyzw=(0.0, 0.0, 0.0, 1.0), frame_id=""),
    policy_request(rotation=2, angle_rad=2 * STEP + 2 * math.pi),
    # The jaws are symmetric: the tool turned by half a turn is the same grasp.
    policy_request(rotation=2, orientation_xyzw=(math.cos(2 * STEP / 2 + math.pi / 2),
                                                 math.sin(2 * STEP / 2 + math.pi / 2), 0.0, 0.0)),
    policy_request(grasp_depth_m=0.01),
], ids=["policy", "push_corner", "last_cell", "no_pose", "unset_orientation", "angle_plus_2pi", "half_turn",
        "shallow"])
def test_good_requests_pass(request_):
    validate_request(request_, CELL, EXECUTOR)


@pytest.mark.parametrize("changes, field, words", [
    ({"primitive": 7}, "primitive 7", "neither PUSH"),
    ({"row": -1}, "pixel_row -1", "outside the heightmap grid"),
    ({"row": 10000}, "pixel_row 10000", "outside the heightmap grid"),
    ({"col": COLS}, f"pixel_col {COLS}", "outside the heightmap grid"),
    ({"rotation": 99}, "rotation_index 99", "outside 0..15"),
    ({"rotation": -1}, "rotation_index -1", "outside 0..15"),
    ({"angle_rad": math.inf}, "angle inf", "not a finite number"),
    ({"angle_rad": math.nan}, "angle nan", "not a finite number"),
    ({"angle_rad": 0.3}, "angle 0.3000", "does not match rotation_index 3"),
    ({"grasp_depth_m": -0.01}, "grasp_depth -0.01", ">= 0"),
    ({"grasp_depth_m": math.nan}, "grasp_depth nan", "finite"),
    ({"frame_id": "map"}, "pose.header.frame_id 'map'", "is not 'base'"),
    # The old stamp (numbers in base, name base_link) must not be turned into (-x, -y): refused, with why.
    ({"frame_id": "base_link"}, "pose.header.frame_id 'base_link'", "turned pi about z"),
    ({"xy_m": (math.nan, 0.0)}, "pose.pose.position", "non-finite"),
    ({"z_m": math.inf}, "pose.pose.position", "non-finite"),
    ({"xy_m": (-0.9, 0.0)}, "pose.pose.position", "outside the workspace"),
    ({"xy_m": (-0.5, 0.0)}, "pose.pose.position", "not on pixel_row 100, pixel_col 120"),
    ({"orientation_xyzw": (0.0, 0.0, 0.0, 2.0)}, "pose.pose.orientation", "not a unit quaternion"),
    ({"orientation_xyzw": (math.nan, 0.0, 0.0, 1.0)}, "pose.pose.orientation", "not a unit quaternion"),
    # The tool turned by the angle but pointing up, not down.
    ({"orientation_xyzw": (0.0, 0.0, math.sin(3 * STEP / 2), math.cos(3 * STEP / 2))}, "pose.pose.orientation",
     "from the top-down tool"),
], ids=lambda v: str(v)[:40] if isinstance(v, dict) else None)
def test_bad_requests_are_refused_naming_the_field(changes, field, words):
    with pytest.raises(InvalidRequest) as refused:
        validate_request(policy_request(**changes), CELL, EXECUTOR)
    assert isinstance(refused.value, ValueError)
    assert str(refused.value).startswith(field) and words in str(refused.value), str(refused.value)


def test_the_rotation_count_is_a_setting():
    eight = dataclasses.replace(EXECUTOR, num_rotations=8)
    validate_request(policy_request(rotation=3, angle_rad=3 * 2 * math.pi / 8, orientation_xyzw=None), CELL, eight)
    with pytest.raises(InvalidRequest, match="rotation_index 9 is outside 0..7"):
        validate_request(policy_request(rotation=9), CELL, eight)
    with pytest.raises(ValueError, match="num_rotations must be even"):
        ExecutorConfig.from_parameters({"num_rotations": 3})
