"""The 11 upstream test cases in the cell: the rendered heightmap matches the true footprints and
heights, and every object rests on the table or another block without interpenetrating."""
import numpy as np
import pytest
from numpy.lib.stride_tricks import sliding_window_view

from vpg_sim_bridge.ground_truth import quaternion_to_matrix, true_heightmap
from vpg_sim_bridge.objects import MESH_NAMES, arch_convex_parts, load_block_asset
from vpg_sim_bridge.test_cases import load_frame_fit, parse_test_case, shifted_arrangement, upstream_test_cases
from sim_fixtures import cell  # noqa: F401 (fixture)

CASES = upstream_test_cases()
IN_WORKSPACE = (4, 5, 3, 5, 5, 6, 3, 6, 6, 5, 4)  # test_cases_summary.txt


def test_all_upstream_cases_are_found():
    assert [c.name for c in CASES] == [f"test-10-obj-{i:02d}.txt" for i in range(11)]


def test_frame_fit_puts_resting_objects_on_the_table():
    fit = load_frame_fit()
    meshes = {m: load_block_asset(m).triangles for m in MESH_NAMES}
    for case in CASES:
        for obj in parse_test_case(case, fit):
            if -0.05 < obj.position[2] < 0.1 and -0.724 < obj.position[0] < -0.276 and abs(obj.position[1]) < 0.224:
                lowest = (meshes[obj.mesh].vertices @ obj.rotation.T)[:, 2].min() + obj.position[2]
                assert lowest == pytest.approx(0.001, abs=0.0015) or lowest > 0.02, (case.name, obj.name)


def test_arch_parts_cover_the_arch_and_leave_its_tunnel_open():
    vertices = load_block_asset("1.obj").triangles.vertices
    parts = arch_convex_parts(vertices)
    corners = np.concatenate(parts)
    np.testing.assert_allclose(corners.min(axis=0), vertices.min(axis=0), atol=1e-9)
    np.testing.assert_allclose(corners.max(axis=0), vertices.max(axis=0), atol=1e-9)
    # No part reaches into the tunnel (radius 2.5 cm about the bottom-face axis).
    radius = (vertices[:, 2].max() - vertices[:, 2].min()) / 2
    r = np.hypot(corners[:, 0], corners[:, 2] - vertices[:, 2].min())
    assert r.min() >= radius * np.cos(np.pi / 8) - 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(CASES)))
def test_case_heightmap_matches_ground_truth(cell, index):
    compute_heightmap = pytest.importorskip("vpg_perception.heightmap").compute_heightmap
    config = cell.config
    count = cell.reset_scene(test_case=str(CASES[index]))
    assert count == IN_WORKSPACE[index]
    rgb, depth = cell.render_camera()
    _, height = compute_heightmap(rgb, depth, config.camera.intrinsics, config.camera.pose_matrix,
                                  config.workspace.as_limits(), config.heightmap_resolution)
    meshes = {m: cell.object_asset(m).triangles for m in MESH_NAMES}
    truth = true_heightmap([s for s in cell.object_states() if s.in_workspace], meshes, config.workspace,
                           config.heightmap_resolution)
    seen, occupied = height > 0.01, truth > 0.01
    iou = (seen & occupied).sum() / (seen | occupied).sum()
    assert iou >= 0.9, f"IoU {iou:.3f}"
    # Flat tops: cells whose 5x5 neighbourhood of true heights varies by under 1 mm.
    window = sliding_window_view(np.pad(truth, 2, mode="edge"), (5, 5))
    flat = occupied & (window.max(axis=(-1, -2)) - window.min(axis=(-1, -2)) < 0.001)
    assert flat.sum() > 200
    assert np.abs(height - truth)[flat].max() <= 0.003

    # At rest on the table (or on another block), no interpenetration.
    p = cell.bullet
    bodies = cell.object_bodies()
    for state in cell.object_states():
        body = bodies[state.name]
        assert np.linalg.norm(p.getBaseVelocity(body)[0]) < 0.01, state.name
        contacts = p.getContactPoints(bodyA=body)
        assert contacts, f"{state.name} touches nothing"
        deepest = min(c[8] for c in contacts)
        assert deepest > -0.002, f"{state.name} penetrates by {-deepest * 1000:.1f} mm"
        lowest = (meshes[state.mesh].vertices @ quaternion_to_matrix(state.quaternion_xyzw).T)[:, 2].min()
        assert lowest + state.position[2] > cell.config.table_height - 0.002, state.name


def test_seeded_rigid_shift_keeps_the_arrangement_and_varies_with_the_seed():
    placed = parse_test_case(CASES[3])
    def points(objects):  # each object's centre and a point 5 cm along its own x axis
        return np.array([p for o in objects for p in (np.array(o.position), o.position + o.rotation @ [0.05, 0, 0])])

    original = points(placed)
    np.testing.assert_array_equal(points(shifted_arrangement(placed, 0)), original)
    distances = np.linalg.norm(original[:, None] - original[None], axis=-1)
    moves = []
    for seed in (1, 2, 3):
        shifted = shifted_arrangement(placed, seed)
        moved = points(shifted)
        np.testing.assert_array_equal(points(shifted_arrangement(placed, seed)), moved)  # same seed, same scene
        np.testing.assert_allclose(np.linalg.norm(moved[:, None] - moved[None], axis=-1), distances, atol=1e-12)
        np.testing.assert_allclose(moved[:, 2], original[:, 2], atol=1e-12)  # still resting where they rested
        for obj, before in zip(shifted, placed):  # turned, not deformed
            np.testing.assert_allclose(obj.rotation.T @ obj.rotation, before.rotation.T @ before.rotation, atol=1e-12)
        centre_shift = np.linalg.norm(np.mean(moved[::2, :2], 0) - np.mean(original[::2, :2], 0))
        assert 0 < centre_shift <= 0.003 * np.sqrt(2) + 1e-12
        moves.append(np.abs(moved - original).max())
    assert len(set(np.round(moves, 9))) == 3 and max(moves) < 0.02  # seeds differ; millimetres, not centimetres
