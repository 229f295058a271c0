"""Lens distortion: a pattern seen through a plumb_bob lens undistorts back to within a pixel, depth is
resampled without blending, zero D costs nothing, and the frame pipeline removes the camera_info's D
before projecting (its heightmap of a distorted frame is the pinhole frame's)."""
import cv2
import numpy as np
import pytest

from vpg_perception.cell_config import load_cell_config
from vpg_perception.frame_pipeline import FrameRejected, HeightmapPipeline
from vpg_perception.synthetic_scene import random_boxes, render
from vpg_perception.undistort import Undistortion, has_distortion, undistortion_for

CELL = load_cell_config()
K = CELL.camera.intrinsics
W, H = CELL.camera.width, CELL.camera.height
# Barrel distortion stronger than a RealSense colour lens (about 8 px at the workspace's edge, more
# in the corners), with a little tangential and k3.
D = [-0.4, 0.15, 0.001, -0.0015, -0.02]


def through_lens(image, d, interpolation):
    """What a camera with distortion ``d`` records of the pinhole ``image``: distorted pixel q shows
    the pinhole pixel that q undistorts to."""
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    pixels = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    ideal = cv2.undistortPoints(pixels, K, np.array(d), R=None, P=K,
                                criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-6)).reshape(H, W, 2)
    return cv2.remap(image, ideal[..., 0].astype(np.float32), ideal[..., 1].astype(np.float32), interpolation,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def dot_pattern():
    """White dots of radius 5 px on a 12 x 9 grid over the whole image, and their centres (x, y)."""
    image = np.zeros((H, W, 3), np.uint8)
    centres = [(round(x), round(y)) for y in np.linspace(30, H - 30, 9) for x in np.linspace(30, W - 30, 12)]
    for x, y in centres:
        cv2.circle(image, (x, y), 5, (255, 255, 255), -1, lineType=cv2.LINE_AA)
    return image, np.array(centres)


def dot_centres(image):
    gray = image[..., 0].astype(np.float64)
    count, labels = cv2.connectedComponents((gray > 40).astype(np.uint8))
    found = []
    for label in range(1, count):
        mask = labels == label
        v, u = np.nonzero(mask)
        weight = gray[mask]
        found.append((np.sum(u * weight) / weight.sum(), np.sum(v * weight) / weight.sum()))
    return np.array(found)


def nearest_error(found, truth):
    return np.array([np.min(np.linalg.norm(truth - p, axis=1)) for p in found])


def test_a_distorted_dot_pattern_undistorts_back_within_a_pixel():
    pattern, truth = dot_pattern()
    distorted = through_lens(pattern, D, cv2.INTER_LINEAR)
    seen = dot_centres(distorted)
    assert len(seen) == len(truth)
    assert nearest_error(seen, truth).max() > 8.0  # the lens moves the outer dots by many pixels
    restored = dot_centres(Undistortion(K, D, "plumb_bob", W, H).color(distorted))
    assert len(restored) == len(truth)
    errors = nearest_error(restored, truth)
    assert errors.max() < 1.0, errors.max()
    assert np.median(errors) < 0.3


def test_depth_takes_the_nearest_pixel_and_never_blends_an_edge():
    depth = np.full((H, W), 0.7, np.float32)
    depth[100:300, 150:400] = 0.65  # a 5 cm box
    depth[0:20, :] = 0.0            # no return
    restored = Undistortion(K, D, "plumb_bob", W, H).depth(through_lens(depth, D, cv2.INTER_NEAREST))
    assert restored.dtype == np.float32
    assert set(np.unique(restored).tolist()) <= {0.0, np.float32(0.65), np.float32(0.7)}
    # The box is back where it was, to within a pixel on each edge.
    rows, cols = np.nonzero(restored == np.float32(0.65))
    assert abs(rows.min() - 100) <= 1 and abs(rows.max() - 299) <= 1
    assert abs(cols.min() - 150) <= 1 and abs(cols.max() - 399) <= 1


def test_zero_d_is_no_work_and_repeated_camera_info_reuses_the_maps():
    assert undistortion_for(K, [0.0] * 5, "plumb_bob", W, H) is None
    assert undistortion_for(K, [], "", W, H) is None
    assert not has_distortion([0.0, -0.0, 0.0]) and has_distortion([0.0, 1e-6])
    first = undistortion_for(K, D, "plumb_bob", W, H)
    assert undistortion_for(K, list(D), "plumb_bob", W, H, previous=first) is first
    assert undistortion_for(K, D[:4] + [0.0], "plumb_bob", W, H, previous=first) is not first
    assert undistortion_for(K, D + [0.0] * 3, "rational_polynomial", W, H) is not None


@pytest.mark.parametrize("d, model, message", [
    ([0.1, 0.0, 0.0, 0.0], "equidistant", "not supported"),
    ([0.1, 0.0, 0.0], "plumb_bob", "needs 5 finite"),
    ([0.1, 0.0, np.nan, 0.0, 0.0], "plumb_bob", "needs 5 finite"),
    ([0.1] * 5, "", "not supported"),
])
def test_unusable_distortion_is_refused_naming_it(d, model, message):
    with pytest.raises(ValueError, match=message):
        undistortion_for(K, d, model, W, H)


def heightmap_of(color, depth_m, d=(), model=""):
    pipeline = HeightmapPipeline(CELL.camera.pose_matrix, CELL.workspace, CELL.heightmap_resolution)
    pipeline.set_camera_info("color_info", K, W, H, d, model)
    pipeline.add_color(1, color)
    return pipeline.add_depth(1, depth_m).height


def test_pipeline_removes_the_distortion_before_projecting():
    rng = np.random.default_rng(5)
    frame = render(CELL.camera, random_boxes(CELL.workspace, 12, rng), rng, noise_m=0.0, dropout=0.0)
    pinhole = heightmap_of(frame.color, frame.depth_m)
    color = through_lens(frame.color, D, cv2.INTER_LINEAR)
    depth = through_lens(frame.depth_m, D, cv2.INTER_NEAREST)
    corrected = heightmap_of(color, depth, D, "plumb_bob")
    ignored = heightmap_of(color, depth)
    wrong_corrected = np.count_nonzero(np.abs(corrected - pinhole) > 0.005)
    wrong_ignored = np.count_nonzero(np.abs(ignored - pinhole) > 0.005)
    occupied = np.count_nonzero(pinhole > 0.005)
    assert wrong_ignored > 0.1 * occupied  # ignoring D moves the boxes by centimetres
    assert wrong_corrected < 0.02 * occupied, (wrong_corrected, occupied, wrong_ignored)


def test_pipeline_refuses_unusable_distortion_and_frames_in_another_frame():
    pipeline = HeightmapPipeline(CELL.camera.pose_matrix, CELL.workspace, CELL.heightmap_resolution,
                                 camera_frame="camera_color_optical_frame")
    with pytest.raises(FrameRejected, match="not supported") as refused:
        pipeline.set_camera_info("color_info", K, W, H, [0.1, 0, 0, 0], "equidistant")
    assert refused.value.kind == "bad_camera_info" and pipeline.color_info is None
    pipeline.check_frame("color", "camera_color_optical_frame")
    pipeline.check_frame("depth", "")
    with pytest.raises(FrameRejected, match="camera_depth_optical_frame") as refused:
        pipeline.check_frame("depth", "camera_depth_optical_frame")
    assert refused.value.kind == "wrong_frame"
    stats = pipeline.stats
    assert (stats.received["depth"], stats.rejected["depth"], stats.rejected_kinds["wrong_frame"]) == (1, 1, 1)
    # Without a configured frame nothing is checked (the library's own callers).
    HeightmapPipeline(CELL.camera.pose_matrix, CELL.workspace, CELL.heightmap_resolution).check_frame("color", "x")
