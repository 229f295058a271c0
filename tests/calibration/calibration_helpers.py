"""Helpers of the calibration tests: a perturbed copy of the sim config, and the heightmap IoU
check of tests/sim_bridge/test_test_cases.py with the camera rendering from its true pose while
perception uses a (calibrated or perturbed) config."""
import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from conftest import CONFIG
from vpg_perception.calibration import matrix_to_quaternion, perturb_pose
from vpg_perception.cell_config import load_cell_config
from vpg_perception.config_writer import update_calibration_text

TRUE_POSE = list(load_cell_config(CONFIG / "sim_cell.yaml").camera.pose_xyz_quat)


def perturbed_config(tmp_path, translation_m=0.05, rotation_deg=5.0, seed=0):
    """A copy of config/sim_cell.yaml whose camera_pose is off by 5 cm and 5 degrees."""
    true = load_cell_config(CONFIG / "sim_cell.yaml").camera.pose_matrix
    off = perturb_pose(true, translation_m, math.radians(rotation_deg), seed)
    path = tmp_path / "sim_cell.yaml"
    path.write_text(update_calibration_text((CONFIG / "sim_cell.yaml").read_text(),
                                            [*off[:3, 3], *matrix_to_quaternion(off[:3, :3])]))
    return path


def heightmap_iou(config_path, test_case) -> tuple[float, float]:
    """(IoU of seen (> 1 cm) and truly occupied heightmap cells, largest height error on flat tops in
    metres) for one test case, the camera at its true pose, the heightmap computed with
    ``config_path``'s camera_pose and depth_scale."""
    from vpg_perception.heightmap import compute_heightmap
    from vpg_sim_bridge.cell import SimCell
    from vpg_sim_bridge.ground_truth import true_heightmap
    from vpg_sim_bridge.objects import MESH_NAMES

    config = load_cell_config(config_path)
    cell = SimCell(config, true_camera_pose=TRUE_POSE)
    try:
        cell.reset_scene(test_case=str(test_case))
        rgb, depth = cell.render_camera()
        _, height = compute_heightmap(rgb, depth * np.float32(config.depth_scale), config.camera.intrinsics,
                                      config.camera.pose_matrix, config.workspace.as_limits(),
                                      config.heightmap_resolution)
        meshes = {m: cell.object_asset(m).triangles for m in MESH_NAMES}
        truth = true_heightmap([s for s in cell.object_states() if s.in_workspace], meshes, config.workspace,
                               config.heightmap_resolution)
    finally:
        cell.close()
    seen, occupied = height > 0.01, truth > 0.01
    # Flat tops as in test_test_cases: cells whose 5x5 neighbourhood of true heights varies < 1 mm.
    window = sliding_window_view(np.pad(truth, 2, mode="edge"), (5, 5))
    flat = occupied & (window.max(axis=(-1, -2)) - window.min(axis=(-1, -2)) < 0.001)
    return float((seen & occupied).sum() / (seen | occupied).sum()), float(np.abs(height - truth)[flat].max())
