"""`vpg calibrate` over the real topics: sim_node (camera at its true pose, checkerboard on the tool)
started on a config copy whose camera_pose is off by 5 cm and 5 degrees; the CLI moves the arm
through the trajectory topic, takes the camera topics, and writes the true pose back."""
import json
import math
import subprocess

import pytest

from calibration_helpers import TRUE_POSE, perturbed_config
from conftest import node_env
from vpg_perception.calibration import pose_difference
from vpg_perception.cell_config import load_cell_config, pose_to_matrix

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_calibrate_against_sim_node(tmp_path, node_processes):
    config = perturbed_config(tmp_path)
    sim = node_processes.start(node_processes.executable("sim_node"), "--ros-args", "--params-file", config,
                               "-p", "calibration_target:=true", "-p", "default_num_objects:=0",
                               "-p", f"true_camera_pose:=[{', '.join(f'{float(v):.6f}' for v in TRUE_POSE)}]")
    done = subprocess.run([str(node_processes.executable("vpg")), "calibrate", "--config", str(config),
                           "--out", str(tmp_path / "out"), "--json", "--wait-s", "90"],
                          env=node_env(), capture_output=True, text=True, timeout=240)
    assert sim.poll() is None, "sim_node died"
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads(done.stdout)
    assert summary["ok"] and summary["written"] and not summary["inprocess"]
    moved_m, turned_rad = pose_difference(load_cell_config(config).camera.pose_matrix, pose_to_matrix(TRUE_POSE))
    assert moved_m < 0.003 and math.degrees(turned_rad) < 0.3, (moved_m, math.degrees(turned_rad))
    assert "[27/27]" in done.stderr  # progress per grid point
    assert summary["inliers"] == summary["detected"] == 27, [p for p in summary["points"] if not p["inlier"]]
