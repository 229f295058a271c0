"""Pure parts behind heightmap_node: stamp pairing and the frame pipeline's checks."""
import numpy as np
import pytest

from vpg_perception.cell_config import load_cell_config
from vpg_perception.frame_pipeline import FrameRejected, HeightmapPipeline
from vpg_perception.heightmap import compute_heightmap
from vpg_perception.stamp_pairing import StampPairer
from vpg_perception.synthetic_scene import random_boxes, render

CELL = load_cell_config()


def test_exact_pairing_uses_each_frame_once():
    pairer = StampPairer(tolerance_ns=0)
    assert pairer.add_color(100, "c100") is None
    assert pairer.add_depth(90, "d90") is None
    pair = pairer.add_depth(100, "d100")
    assert (pair.stamp_ns, pair.color, pair.depth) == (100, "c100", "d100")
    assert pairer.add_depth(100, "again") is None  # c100 is used up
    assert len(pairer) == 1  # d90 went with the pair, "again" waits


def test_tolerance_picks_the_closest_and_never_pairs_backwards():
    pairer = StampPairer(tolerance_ns=10)
    pairer.add_depth(95, "d95")
    pairer.add_depth(103, "d103")
    pair = pairer.add_color(101, "c101")
    assert pair.depth == "d103" and pair.depth_stamp_ns == 103
    assert pairer.add_color(96, "c96") is None  # d95 was dropped with the pair
    assert pairer.add_color(200, "c200") is None
    assert pairer.add_depth(215, "d215") is None  # 15 ns > tolerance


def test_capacity_bounds_unmatched_frames_and_backward_stamps_reset():
    pairer = StampPairer(tolerance_ns=0, capacity=3)
    for stamp in range(10):
        pairer.add_color(stamp, stamp)
    assert len(pairer) == 3
    pairer.add_color(2, "after reset")  # time went backwards: a new time line
    assert len(pairer) == 1
    assert pairer.add_depth(2, "d").color == "after reset"
    with pytest.raises(ValueError):
        StampPairer(tolerance_ns=-1)


def make_pipeline(**kwargs):
    pipeline = HeightmapPipeline(CELL.camera.pose_matrix, CELL.workspace, CELL.heightmap_resolution, **kwargs)
    return pipeline


def good_frame(seed=0):
    rng = np.random.default_rng(seed)
    return render(CELL.camera, random_boxes(CELL.workspace, 8, rng), rng)


def test_pipeline_pairs_and_computes_the_library_heightmap():
    pipeline = make_pipeline()
    frame = good_frame()
    k = CELL.camera.intrinsics
    pipeline.set_camera_info("color_info", k, 640, 480)
    assert pipeline.add_depth(5, frame.depth_m) is None
    data = pipeline.add_color(5, frame.color)
    expected = compute_heightmap(frame.color, frame.depth_m, k, CELL.camera.pose_matrix, CELL.workspace,
                                 CELL.heightmap_resolution)
    assert data.stamp_ns == 5 and data.resolution == CELL.heightmap_resolution
    assert np.array_equal(data.color, expected[0]) and np.array_equal(data.height, expected[1])
    assert pipeline.stats.heightmaps == 1 and pipeline.stats.rejected_total == 0


def test_pipeline_rejects_bad_frames_with_reasons_and_keeps_working():
    pipeline = make_pipeline(min_valid_depth_fraction=0.05)
    frame = good_frame(1)
    with pytest.raises(FrameRejected, match="no colour camera_info"):
        pipeline.add_color(1, frame.color)
    with pytest.raises(FrameRejected, match="3x3"):
        pipeline.set_camera_info("color_info", np.zeros((3, 3)), 640, 480)
    pipeline.set_camera_info("color_info", CELL.camera.intrinsics, 640, 480)
    cases = [
        ("color", lambda: pipeline.add_color(2, frame.color[:240]), "640x240"),
        ("color", lambda: pipeline.add_color(2, frame.color[..., 0]), "HxWx3"),
        ("depth", lambda: pipeline.add_depth(2, np.zeros((480, 640), np.float32)), "0.0% of depth"),
        ("depth", lambda: pipeline.add_depth(2, np.full((480, 640), np.nan, np.float32)), "have a return"),
        ("depth", lambda: pipeline.add_depth(2, frame.depth_mm), "float metres"),
        ("depth", lambda: pipeline.add_depth(2, frame.depth_m[:, :600]), "600x480"),
    ]
    for source, call, reason in cases:
        with pytest.raises(FrameRejected, match=reason) as caught:
            call()
        assert caught.value.source == source
    assert pipeline.stats.rejected_total == len(cases) + 2
    assert pipeline.stats.rejected["depth"] == 4 and pipeline.stats.rejected["color_info"] == 1
    assert pipeline.stats.rejected_kinds == {"no_camera_info": 1, "bad_camera_info": 1, "size_mismatch": 2,
                                             "bad_array": 2, "blind_depth": 2}
    assert pipeline.add_color(3, frame.color) is None
    assert pipeline.add_depth(3, frame.depth_m).stamp_ns == 3
    assert pipeline.stats.heightmaps == 1


def test_depth_camera_info_must_match_colour():
    pipeline = make_pipeline()
    pipeline.set_camera_info("color_info", CELL.camera.intrinsics, 640, 480)
    pipeline.set_camera_info("depth_info", CELL.camera.intrinsics, 320, 240)
    with pytest.raises(FrameRejected, match="aligned depth camera_info"):
        pipeline.add_depth(1, good_frame().depth_m)
