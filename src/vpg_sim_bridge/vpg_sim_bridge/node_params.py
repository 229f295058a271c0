"""Parameter defaults of sim_node: the sim cell's values, so the node runs with no arguments."""
from __future__ import annotations

from vpg_perception.cell_config import builtin_cell_parameters

# The shared "/**" cell parameters sim_node uses (the jaw and depth_scale are the executor's and
# perception's business, not the simulated cell's).
SHARED_PARAMETERS = ("workspace", "heightmap_resolution", "camera_pose", "camera_intrinsics", "camera_width",
                     "camera_height", "table_height", "drop_position", "tool_length", "joint_names",
                     "joint_position_limits", "joint_velocity_limit", "home_joint_positions",
                     "calibration_squares", "calibration_square_m", "calibration_target_offset", "ur_type",
                     "ur_calibration_file", "camera_frame")

# sim_node's own parameters (mirrored in the sim_node section of config/sim_cell.yaml).
NODE_DEFAULTS = {
    "time_step_s": 1.0 / 240.0,
    "real_time_factor": 1.0,
    "clock_rate_hz": 100.0,
    "joint_state_rate_hz": 50.0,
    "camera_rate_hz": 10.0,
    "scene_state_rate_hz": 2.0,
    # /force_torque_sensor_broadcaster/wrench and /sim/contacts (the UR controller's 125 Hz).
    "wrench_rate_hz": 125.0,
    # The tool_contact_controller stand-in (tool_contact_standin): while a goal runs, the arm stops
    # when the mean contact |F| of 3 control cycles passes this (N).
    "tool_contact_force_n": 5.0,
    "render_without_subscribers": False,
    "camera_view": "config",
    "default_num_objects": 10,
    "seed": 0,
    "test_case": "",
    # Draw the "/**" calibration_* checkerboard on the tool (for `vpg calibrate`).
    "calibration_target": False,
    # The most objects of one scene: a /sim/reset random drop (num_objects) or the object lines of a
    # test-case file; more is refused before the scene changes. 60 drop in about 2.5 s of one core.
    "max_objects": 60,
    # /sim/reset answers within this many seconds (wall clock), whatever happens in the cell.
    "reset_timeout_s": 30.0,
}
# Folders (string array) whose test-case files /sim/reset may open, besides the shipped cases
# (test_cases.shipped_test_case_roots()); a path is resolved (symlinks, "..") before the check. Unset
# = the shipped cases only. Declared by type: an empty list has no type in a parameter file.
TEST_CASE_ROOTS = "test_case_roots"
# Where the simulated camera really is (x y z qx qy qz qw, base_link), when it should differ from the
# "/**" camera_pose that perception uses (to test a calibration); unset = camera_pose. A double
# array with no default: declared by type, so the node runs without it.
TRUE_CAMERA_POSE = "true_camera_pose"


def shared_defaults() -> dict:
    """Declared defaults of the shared cell parameters: the built-in sim cell values (the cell's
    parameter file, passed as --params-file, gives the real ones; the node never reads it)."""
    return builtin_cell_parameters(SHARED_PARAMETERS)
