"""Perception applies the calibrated depth_scale: the cell config reads it (default 1.0) and the
heightmap pipeline computes from depth x depth_scale."""
import numpy as np
import pytest

from conftest import CONFIG
from vpg_perception.cell_config import CellConfig, load_cell_config, read_node_parameters
from vpg_perception.frame_pipeline import HeightmapPipeline
from vpg_perception.heightmap import compute_heightmap
from vpg_perception.synthetic_scene import random_boxes, render

CELL = load_cell_config(CONFIG / "sim_cell.yaml")


def test_cell_config_reads_depth_scale_and_refuses_nonsense():
    params = read_node_parameters(CONFIG / "sim_cell.yaml")
    assert CELL.depth_scale == params["depth_scale"] == 1.0
    assert CellConfig.from_parameters({**params, "depth_scale": 1.01}).depth_scale == 1.01
    assert CellConfig.from_parameters({k: v for k, v in params.items() if k != "depth_scale"}).depth_scale == 1.0
    with pytest.raises(ValueError, match="depth_scale"):
        CellConfig.from_parameters({**params, "depth_scale": 0.0})


def test_pipeline_scales_the_depth_before_the_heightmap():
    rng = np.random.default_rng(0)
    frame = render(CELL.camera, random_boxes(CELL.workspace, 6, rng), rng)
    scale = 0.99
    pipeline = HeightmapPipeline(CELL.camera.pose_matrix, CELL.workspace, CELL.heightmap_resolution, depth_scale=scale)
    pipeline.set_camera_info("color_info", CELL.camera.intrinsics, 640, 480)
    pipeline.add_depth(7, frame.depth_m)
    data = pipeline.add_color(7, frame.color)
    expected = compute_heightmap(frame.color, frame.depth_m * np.float32(scale), CELL.camera.intrinsics,
                                 CELL.camera.pose_matrix, CELL.workspace, CELL.heightmap_resolution)
    plain = compute_heightmap(frame.color, frame.depth_m, CELL.camera.intrinsics, CELL.camera.pose_matrix,
                              CELL.workspace, CELL.heightmap_resolution)
    assert np.array_equal(data.height, expected[1])
    assert not np.array_equal(data.height, plain[1])  # 1 % of 0.7 m raises every surface by ~7 mm
