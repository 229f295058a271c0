"""`vpg calibrate --inprocess` end to end on a config perturbed by 5 cm and 5 degrees: the true
camera pose comes back within 3 mm and 0.3 degrees, only the calibration lines of the file change,
the heightmap IoU check passes again; the bad cases fail with exit 1 and write nothing."""
import difflib
import json
import math

import numpy as np
import pytest

from calibration_helpers import TRUE_POSE, heightmap_iou, perturbed_config
from vpg_bringup.calibration import cli as calibrate_cli
from vpg_perception.calibration import pose_difference
from vpg_perception.cell_config import load_cell_config, pose_to_matrix
from vpg_sim_bridge.test_cases import upstream_test_cases

TRUE = ["--true-camera-pose", *map(str, TRUE_POSE)]


def run(config, out, *extra):
    return calibrate_cli.main(["--inprocess", "--config", str(config), "--out", str(out), "--json", *TRUE, *extra])


def test_recovers_the_true_pose_and_the_heightmap(tmp_path, capsys):
    config = perturbed_config(tmp_path)
    before = config.read_text()
    case = upstream_test_cases()[3]
    assert heightmap_iou(config, case)[0] < 0.9  # the perturbed pose really spoils the heightmap

    assert run(config, tmp_path / "out") == 0
    summary = json.loads(capsys.readouterr().out)
    calibrated = load_cell_config(config)
    moved_m, turned_rad = pose_difference(calibrated.camera.pose_matrix, pose_to_matrix(TRUE_POSE))
    assert moved_m < 0.003 and math.degrees(turned_rad) < 0.3, (moved_m, math.degrees(turned_rad))
    assert calibrated.depth_scale == pytest.approx(1.0, abs=0.005)
    assert summary["ok"] and summary["written"] and summary["rms_mm"] < 1.0
    assert summary["detected"] == summary["grid_points"] == len(summary["points"])
    assert all(p["residual_m"] is not None for p in summary["points"])
    assert (tmp_path / "out" / "calibration.png").stat().st_size > 0
    assert (tmp_path / "sim_cell.yaml.bak").read_text() == before
    changes = [l for l in difflib.ndiff(before.splitlines(), config.read_text().splitlines()) if l[:1] in "+-"]
    assert {c[2:].split(":")[0].strip() for c in changes} == {"camera_pose", "depth_scale"}

    iou, flat_error_m = heightmap_iou(config, case)
    assert iou >= 0.9 and flat_error_m <= 0.003, (iou, flat_error_m)


def test_dry_run_reports_but_writes_nothing(tmp_path, capsys):
    config = perturbed_config(tmp_path)
    before = config.read_text()
    assert run(config, tmp_path / "out", "--dry-run", "--counts", "2", "2", "2", "--min-detections", "8") == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["ok"] and not summary["written"]
    assert np.linalg.norm(np.array(summary["camera_pose"][:3]) - TRUE_POSE[:3]) < 0.003
    assert config.read_text() == before and not (tmp_path / "sim_cell.yaml.bak").exists()


@pytest.mark.parametrize("extra, message", [
    (["--x", "-0.9", "-0.3"], "not reachable"),                 # outside the workspace: refused before moving
    # A larger board (the in-process cell draws what it is told) leaves the view at half the points.
    (["--squares", "7", "6"], "fewer than min_detections 8"),
    (["--max-rms-mm", "0.01"], "above max_rms_m"),              # residuals over the threshold
])
def test_bad_cases_fail_clearly_and_write_nothing(tmp_path, capsys, extra, message):
    config = perturbed_config(tmp_path)
    before = config.read_text()
    assert run(config, tmp_path / "out", "--counts", "2", "2", "2", "--min-detections", "8", *extra) == 1
    summary = json.loads(capsys.readouterr().out)
    assert not summary["ok"] and message in summary["error"], summary["error"]
    assert config.read_text() == before and not (tmp_path / "sim_cell.yaml.bak").exists()
    assert (tmp_path / "out" / "calibration.json").is_file()
