"""The camera's mirror world: in-process and in a child process it renders what the cell holds."""
import numpy as np

from sim_fixtures import cell, lone_cube_case  # noqa: F401 (fixtures)
from vpg_sim_bridge.renderer import RenderProcess


def test_render_process_gives_the_in_process_frame(cell, lone_cube_case):
    cell.reset_scene(test_case=str(lone_cube_case))
    snapshot = cell.visual_snapshot()
    rgb, depth = cell.render_camera()
    process = RenderProcess(cell.config.camera, cell.render_settings)
    try:
        rgb_p, depth_p = process.render(snapshot)
    finally:
        process.close()
    assert not process._process.is_alive()
    np.testing.assert_array_equal(rgb_p, rgb)
    np.testing.assert_array_equal(depth_p, depth)
    assert (np.abs(depth - 0.65) < 1e-3).sum() > 1000  # the cube top, 5 cm above the table


def test_unchanged_scene_reuses_the_frame_and_motion_renders_anew(cell, lone_cube_case):
    cell.reset_scene(test_case=str(lone_cube_case))
    first, _ = cell.render_camera()
    renders = cell.renderer.renders
    cell.step(5)
    again, _ = cell.render_camera()
    assert cell.renderer.renders == renders
    np.testing.assert_array_equal(again, first)
    body = cell.object_bodies()["object_0"]
    cell.bullet.resetBasePositionAndOrientation(body, [-0.45, 0.05, 0.025], [0, 0, 0, 1])
    moved, depth = cell.render_camera()
    assert cell.renderer.renders == renders + 1
    assert not np.array_equal(moved, first)
