"""The least-squares camera pose: exact on clean pairs, close under noise, a depth scale recovered,
outliers removed, and clear errors for pairs that cannot give a pose."""
import math

import numpy as np
import pytest

from vpg_perception.calibration import (CalibrationError, OutlierSettings, calibrate, fit_similarity,
                                        matrix_to_quaternion, perturb_pose, pose_difference, residuals)
from vpg_perception.cell_config import pose_to_matrix

TRUE_POSE = perturb_pose(pose_to_matrix([-0.5, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0]), 0.05, math.radians(5), seed=3)


def pairs(n=27, scale=1.0, noise_m=0.0, seed=0):
    """Base points on a grid under the camera and their camera points, depth shrunk by ``scale``."""
    rng = np.random.default_rng(seed)
    grid = np.stack(np.meshgrid(np.linspace(-0.6, -0.4, 3), np.linspace(-0.1, 0.1, 3), np.linspace(0.1, 0.25, 3)),
                    -1).reshape(-1, 3)[:n]
    inverse = np.linalg.inv(TRUE_POSE)
    camera = (grid @ inverse[:3, :3].T + inverse[:3, 3]) / scale
    return camera + rng.normal(scale=noise_m, size=camera.shape), grid


def test_clean_pairs_give_the_pose_exactly():
    camera, base = pairs()
    pose, scale = fit_similarity(camera, base)
    np.testing.assert_allclose(pose, TRUE_POSE, atol=1e-9)
    assert scale == pytest.approx(1.0, abs=1e-9)


def test_noise_keeps_the_pose_within_a_millimetre_and_a_tenth_of_a_degree():
    camera, base = pairs(noise_m=0.0005)
    result = calibrate(camera, base)
    moved, turned = pose_difference(result.camera_pose, TRUE_POSE)
    assert moved < 0.001 and math.degrees(turned) < 0.1
    assert result.rms_m == pytest.approx(0.0005 * math.sqrt(3), rel=0.5)


def test_depth_scale_is_recovered_and_ignored_when_not_fitted():
    camera, base = pairs(scale=1.02)
    result = calibrate(camera, base)
    assert result.depth_scale == pytest.approx(1.02, abs=1e-9)
    np.testing.assert_allclose(result.camera_pose, TRUE_POSE, atol=1e-9)
    rigid = calibrate(camera, base, fit_depth_scale=False, outliers=OutlierSettings(floor_m=1.0))
    assert rigid.depth_scale == 1.0
    assert rigid.rms_m > 0.002  # a 2 % depth error does not fit rigidly


def test_outliers_are_rejected_and_the_pose_survives_them():
    camera, base = pairs(noise_m=0.0003)
    camera[[4, 17]] += [[0.03, 0.0, 0.0], [0.0, 0.0, -0.05]]
    result = calibrate(camera, base)
    assert sorted(np.flatnonzero(~result.inliers)) == [4, 17]
    moved, turned = pose_difference(result.camera_pose, TRUE_POSE)
    assert moved < 0.001 and math.degrees(turned) < 0.1
    assert result.residuals_m[4] > 0.02 and result.residuals_m[17] > 0.02


def test_residuals_measure_the_model_error():
    camera, base = pairs()
    shifted = base + [0.0, 0.0, 0.004]
    assert residuals(TRUE_POSE, 1.0, camera, shifted) == pytest.approx(np.full(len(base), 0.004))


def test_pairs_that_give_no_pose_are_refused():
    camera, base = pairs()
    with pytest.raises(CalibrationError, match="at least 6"):
        calibrate(camera[:5], base[:5])
    line = np.outer(np.linspace(0, 1, 8), [1.0, 0.0, 0.0])
    with pytest.raises(CalibrationError, match="collinear"):
        fit_similarity(line, line)
    noisy, base = pairs(n=8, noise_m=0.02, seed=1)
    with pytest.raises(CalibrationError, match="disagree"):
        calibrate(noisy, base, outliers=OutlierSettings(k=1.0, floor_m=0.001, min_points=6))


def test_quaternion_round_trips_through_the_config_form():
    for seed in range(5):
        pose = perturb_pose(np.eye(4), 0.0, 2.5, seed=seed)
        back = pose_to_matrix([0, 0, 0, *matrix_to_quaternion(pose[:3, :3])])
        np.testing.assert_allclose(back[:3, :3], pose[:3, :3], atol=1e-12)
