"""Parameter defaults of sim_node: the sim cell's values, so the node runs with no arguments."""
from __future__ import annotations

from vpg_perception.cell_config import builtin_cell_parameters

# The shared "/**" cell parameters sim_node uses (the jaw and depth_scale are the executor's and
# perception's business, not the simulated cell's).
SHARED_PARAMETERS = ("workspace", "heightmap_resolution", "camera_pose", "camera_intrinsics", "camera_width",
                     "camera_height", "table_height", "drop_position", "tool_length", "joint_names",
                     "joint_position_limits", "joint_velocity_limit", "home_joint_positions",
                     "calibration_squares", "calibration_square_m", "calibration_target_offset")

# sim_node's own parameters (mirrored in the sim_node section of config/sim_cell.yaml).
NODE_DEFAULTS = {
    "time_step_s": 1.0 / 240.0,
    "real_time_factor": 1.0,
    "clock_rate_hz": 100.0,
    "joint_state_rate_hz": 50.0,
    "camera_rate_hz": 10.0,
    "scene_state_rate_hz": 2.0,
    "render_without_subscribers": False,
    "camera_view": "config",
    "default_num_objects": 10,
    "seed": 0,
    "test_case": "",
    # Draw the "/**" calibration_* checkerboard on the tool (for `vpg calibrate`).
    "calibration_target": False,
}
# Where the simulated camera really is (x y z qx qy qz qw, base_link), when it should differ from the
# "/**" camera_pose that perception uses (to test a calibration); unset = camera_pose. A double
# array with no default: declared by type, so the node runs without it.
TRUE_CAMERA_POSE = "true_camera_pose"


def shared_defaults() -> dict:
    """Declared defaults of the shared cell parameters: the built-in sim cell values (the cell's
    parameter file, passed as --params-file, gives the real ones; the node never reads it)."""
    return builtin_cell_parameters(SHARED_PARAMETERS)
