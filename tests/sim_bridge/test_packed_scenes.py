"""Packed scenes: the generator's families lay blocks flush (0.5-1 mm apart) inside the workspace,
seeded; a family added later (locked_grid) is given only when asked for, so the default draw gives
the scenes it always gave; scene requests ask for them by "packed[:family]"; every block settles in the cell where it
was placed; the upstream-format writer is the reader's inverse; the shipped packed cases are what
scripts/make_packed_cases.py writes, found by name, and carried by a built wheel."""
import hashlib
import itertools
import math
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from conftest import CONFIG, REPO
from vpg_perception.cell_config import load_cell_config
from vpg_sim_bridge.ground_truth import quaternion_to_matrix
from vpg_sim_bridge.objects import MESH_NAMES, UPSTREAM_COLORS
from vpg_sim_bridge.packed_scenes import (BLOCKS, DRAWN_FAMILIES, FAMILIES, PackSettings, block_size, footprint,
                                          packed_scene, rectangles_overlap)
from vpg_sim_bridge.scenes import PACKED, plan_scene
from vpg_sim_bridge.test_cases import (PlacedObject, euler_xyz, load_frame_fit, packed_cases_dir, packed_test_cases,
                                       parse_test_case, read_test_case, resolve_test_case, rot_x, rot_y, rot_z,
                                       shipped_test_case_roots, write_test_case)
from sim_fixtures import cell  # noqa: F401 (fixture)

WORKSPACE = load_cell_config(CONFIG / "sim_cell.yaml").workspace
FIT = load_frame_fit()
SETTINGS = PackSettings()
KIND_OF_MESH = {block.mesh: kind for kind, block in BLOCKS.items()}
SEEDS = range(8)


def yaw_of(obj: PlacedObject) -> float:
    """The turn about z that, after the kind's flat-lying rotation, gives the object's rotation."""
    turn = obj.rotation @ BLOCKS[KIND_OF_MESH[obj.mesh]].rotation.T
    return math.atan2(turn[1, 0], turn[0, 0])


def rect(obj: PlacedObject, inflate_m: float = 0.0) -> np.ndarray:
    return footprint(KIND_OF_MESH[obj.mesh], obj.position[0], obj.position[1], yaw_of(obj), inflate_m)


def polygon_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two disjoint convex polygons ((N, 2) corners in order): the nearest corner-edge pair."""
    def corner_to_edges(points, poly):
        best = math.inf
        for p in points:
            for k in range(len(poly)):
                s, e = poly[k], poly[(k + 1) % len(poly)]
                t = np.clip(np.dot(p - s, e - s) / np.dot(e - s, e - s), 0.0, 1.0)
                best = min(best, float(np.linalg.norm(p - (s + t * (e - s)))))
        return best
    return min(corner_to_edges(a, b), corner_to_edges(b, a))


def locked_neighbours(objects) -> list[tuple[bool, bool]]:
    """Per object: (whether a block lies against one of its long sides, against one of its ends),
    each 0.5-1 mm away and square to it (centres in line, in the object's own frame)."""
    out = []
    for obj in objects:
        length, depth, _ = block_size(KIND_OF_MESH[obj.mesh])
        yaw = yaw_of(obj)
        c, s = math.cos(yaw), math.sin(yaw)
        side = end = False
        for other in objects:
            if other is obj:
                continue
            dx, dy = np.subtract(other.position[:2], obj.position[:2])
            along, across = c * dx + s * dy, -s * dx + c * dy
            gaps = (SETTINGS.min_gap_m - 1e-9, SETTINGS.max_gap_m + 1e-9)
            side |= abs(along) < 1e-9 and gaps[0] <= abs(across) - depth <= gaps[1]
            end |= abs(across) < 1e-9 and gaps[0] <= abs(along) - length <= gaps[1]
        out.append((side, end))
    return out


def pack_and_loose(objects):
    """(pack, loose): loose objects are those 2 cm or more from every other object."""
    rects = [rect(o) for o in objects]
    nearest = [min(polygon_distance(r, q) for j, q in enumerate(rects) if j != i) for i, r in enumerate(rects)]
    pack = [o for o, d in zip(objects, nearest) if d < 0.02]
    return pack, [o for o, d in zip(objects, nearest) if d >= 0.02], nearest


@pytest.mark.parametrize("family", FAMILIES)
def test_families_lay_flat_blocks_flush_and_inside_the_workspace(family):
    for seed in SEEDS:
        objects = packed_scene(WORKSPACE, seed, family)
        assert [o.name for o in objects] == [f"object_{i}" for i in range(len(objects))]
        colours = [o.color_rgb for o in objects]
        assert len(set(colours)) == len(colours) and set(colours) <= set(UPSTREAM_COLORS)
        for obj in objects:
            kind = KIND_OF_MESH[obj.mesh]
            # Lying flat at rest: the turned block's height is its laid-flat height, its bottom on the table.
            np.testing.assert_allclose(obj.rotation.T @ obj.rotation, np.eye(3), atol=1e-12)
            assert abs(obj.rotation[2, :] @ BLOCKS[kind].rotation.T @ [0, 0, 1]) == pytest.approx(1.0)
            assert obj.position[2] == pytest.approx(block_size(kind)[2] / 2.0, abs=1e-12)
            corners = rect(obj)
            assert corners[:, 0].min() >= WORKSPACE.x_min + SETTINGS.margin_m - 1e-9
            assert corners[:, 0].max() <= WORKSPACE.x_max - SETTINGS.margin_m + 1e-9
            assert corners[:, 1].min() >= WORKSPACE.y_min + SETTINGS.margin_m - 1e-9
            assert corners[:, 1].max() <= WORKSPACE.y_max - SETTINGS.margin_m + 1e-9
        for a, b in itertools.combinations(objects, 2):
            assert not rectangles_overlap(rect(a), rect(b)), (family, seed, a.name, b.name)
        pack, loose, nearest = pack_and_loose(objects)
        meshes = sorted(o.mesh for o in pack)
        if family == "cube_grid":
            assert meshes in (["4.obj"] * 4, ["4.obj"] * 6, ["4.obj"] * 9)
        elif family == "plank_row":
            assert set(meshes) == {"3.obj"} and 3 <= len(meshes) <= 5
        elif family == "long_blocks":
            assert set(meshes) == {"6.obj"} and 2 <= len(meshes) <= 4
        elif family == "mixed":
            assert len(set(meshes)) >= 2 and 4 <= len(meshes) <= 6
        elif family == "locked_grid":
            # One kind longer than the jaw opens (8 cm), 2x2 or 2x3, every block locked along a long
            # side and at an end.
            assert len(set(meshes)) == 1 and meshes[0] in ("3.obj", "6.obj") and len(meshes) in (4, 6)
            assert all(block_size(KIND_OF_MESH[o.mesh])[0] > 0.08 for o in pack)
            assert locked_neighbours(objects) == [(True, True)] * len(objects), (seed, locked_neighbours(objects))
        if family == "pack_with_clutter":
            assert 2 <= len(loose) <= 4 and 2 <= len(pack) <= 6
            # Loose objects keep the clearance from everything (inflating both by half of it).
            for obj in loose:
                assert all(not rectangles_overlap(rect(obj, SETTINGS.clutter_clearance_m / 2 - 1e-6),
                                                  rect(other, SETTINGS.clutter_clearance_m / 2 - 1e-6))
                           for other in objects if other is not obj)
        else:
            assert not loose
        # Flush: each block's nearest neighbour is 0.5-1 mm away (collision surfaces: the arch's margin in).
        for obj, distance in zip(objects, nearest):
            if obj in pack:
                assert SETTINGS.min_gap_m - 1e-9 <= distance <= SETTINGS.max_gap_m + 1e-9, (family, seed, obj.name)


def test_the_same_seed_gives_the_same_scene_and_the_family_is_drawn_first():
    def key(objects):
        return [(o.name, o.mesh, o.color_rgb, o.position, o.rotation.tobytes()) for o in objects]

    drawn = {family: 0 for family in DRAWN_FAMILIES}
    scenes = set()
    for seed in range(40):
        objects = packed_scene(WORKSPACE, seed)
        assert key(objects) == key(packed_scene(WORKSPACE, seed))
        # Seed s without a family is seed s with the family it draws.
        matches = [f for f in DRAWN_FAMILIES if key(packed_scene(WORKSPACE, seed, f)) == key(objects)]
        assert len(matches) == 1
        assert key(packed_scene(WORKSPACE, seed, "locked_grid")) != key(objects)
        drawn[matches[0]] += 1
        scenes.add(str(key(objects)))
    assert all(drawn.values()), drawn
    assert len(scenes) == 40


# sha256 of packed_scene(WORKSPACE, s) for s in 0..50 as scene_digest writes it, taken before
# locked_grid was added: the default draw feeds training runs (and their resumes), so a new family
# must leave it as it was.
DEFAULT_DRAW_SHA256 = "3532007519e3c9eddb2dae806761f550eba4def25989e19a16c9f61aa929094b"


def scene_digest(seeds, family=None) -> str:
    """sha256 over the scenes of ``seeds``: per object its seed, name, mesh, colour, position and
    rotation, each number to 1e-7 (a last-bit difference of a platform's libm does not count)."""
    def fmt(v):
        return f"{round(float(v), 7) + 0.0:.7f}"
    digest = hashlib.sha256()
    for seed in seeds:
        for o in packed_scene(WORKSPACE, seed, family):
            fields = [str(seed), o.name, o.mesh, *map(fmt, o.color_rgb), *map(fmt, o.position),
                      *map(fmt, o.rotation.ravel())]
            digest.update(" ".join(fields).encode() + b"\n")
    return digest.hexdigest()


def test_the_default_draw_is_what_it_was_before_locked_grid():
    assert "locked_grid" in FAMILIES and "locked_grid" not in DRAWN_FAMILIES
    assert FAMILIES[:len(DRAWN_FAMILIES)] == DRAWN_FAMILIES
    assert scene_digest(range(51)) == DEFAULT_DRAW_SHA256
    assert [o.position for o in plan_scene(WORKSPACE, 0, PACKED, 9).objects] == \
        [o.position for o in packed_scene(WORKSPACE, 9)]


def test_locked_grid_is_reproducible_and_draws_both_kinds_and_both_shapes():
    def key(objects):
        return [(o.name, o.mesh, o.color_rgb, o.position, o.rotation.tobytes()) for o in objects]

    scenes = [packed_scene(WORKSPACE, s, "locked_grid") for s in range(20)]
    assert all(key(scene) == key(packed_scene(WORKSPACE, s, "locked_grid")) for s, scene in enumerate(scenes))
    assert len({str(key(scene)) for scene in scenes}) == 20
    assert {(scene[0].mesh, len(scene)) for scene in scenes} == {("3.obj", 4), ("3.obj", 6), ("6.obj", 4),
                                                                 ("6.obj", 6)}
    plan = plan_scene(WORKSPACE, 0, "packed:locked_grid", 5)
    assert [o.position for o in plan.objects] == [o.position for o in packed_scene(WORKSPACE, 5, "locked_grid")]


def test_plan_scene_takes_packed_requests_and_names_the_families_when_one_is_unknown():
    plan = plan_scene(WORKSPACE, 0, "packed:plank_row", 3)
    assert not plan.dropped and "packed" in plan.description
    assert [o.position for o in plan.objects] == [o.position for o in packed_scene(WORKSPACE, 3, "plank_row")]
    assert [o.position for o in plan_scene(WORKSPACE, 5, PACKED, 7).objects] == \
        [o.position for o in packed_scene(WORKSPACE, 7)]
    for bad in ("packed:cubes", "packed:", "packed:CUBE_GRID"):
        with pytest.raises(ValueError, match="unknown packed-scene family.*" + ".*".join(FAMILIES)):
            plan_scene(WORKSPACE, 0, bad, 0)
    with pytest.raises(ValueError, match="seed"):
        plan_scene(WORKSPACE, 0, "packed", -1)
    nine = next(s for s in range(20) if len(packed_scene(WORKSPACE, s, "cube_grid")) == 9)
    with pytest.raises(ValueError, match="max_objects = 8"):
        plan_scene(WORKSPACE, 0, "packed:cube_grid", nine, max_objects=8)
    # A shipped file whose name starts with "packed" is a file, through the roots of /sim/reset too.
    plan = plan_scene(WORKSPACE, 0, "packed-cube_grid-00.txt", 0, roots=shipped_test_case_roots(), frame_fit=FIT)
    assert "test case packed-cube_grid-00.txt" in plan.description


def rotation_errors_deg(placed: np.ndarray, settled: np.ndarray) -> tuple[float, float]:
    """(tilt, yaw) change in degrees between two rotations: the angle between their z axes, and
    the turn about z left once the tilt is taken out."""
    z0, z1 = placed[:, 2], settled[:, 2]
    tilt = math.degrees(math.acos(float(np.clip(z0 @ z1, -1.0, 1.0))))
    delta = settled @ placed.T
    yaw = math.degrees(abs(math.atan2(delta[1, 0] - delta[0, 1], delta[0, 0] + delta[1, 1])))
    return tilt, yaw


def check_settled(sim, plan):
    sim.build_scene(plan, restart_clock=True)
    sim.step(int(round(1.0 / sim.time_step_s)))  # a second more: a slow slide or topple would show
    states = sim.object_states()
    assert [s.name for s in states] == [o.name for o in plan.objects]
    for obj, state in zip(plan.objects, states):
        where = f"{plan.description}: {obj.name} ({obj.mesh})"
        moved = np.linalg.norm(state.position - np.asarray(obj.position))
        assert moved <= 0.003, f"{where} moved {moved * 1000:.1f} mm"
        tilt, yaw = rotation_errors_deg(obj.rotation, quaternion_to_matrix(state.quaternion_xyzw))
        assert tilt <= 3.0 and yaw <= 3.0, f"{where} tilted {tilt:.1f} deg, turned {yaw:.1f} deg"
        assert state.in_workspace, where
        corners = (sim.object_asset(obj.mesh).triangles.vertices @ quaternion_to_matrix(state.quaternion_xyzw).T
                   + state.position)
        assert corners[:, 0].min() > WORKSPACE.x_min and corners[:, 0].max() < WORKSPACE.x_max, where
        assert corners[:, 1].min() > WORKSPACE.y_min and corners[:, 1].max() < WORKSPACE.y_max, where


@pytest.mark.parametrize("family", FAMILIES)
def test_every_object_settles_where_it_was_placed(cell, family):
    for seed in range(4):
        check_settled(cell, cell.plan_scene(0, f"packed:{family}", seed))


def test_shipped_packed_cases_settle_where_they_were_written(cell):
    for path in packed_test_cases():
        check_settled(cell, cell.plan_scene(0, path.name, 0))


def random_rotation(rng):
    q = rng.normal(size=4)
    return quaternion_to_matrix(q / np.linalg.norm(q))


def test_write_test_case_is_the_inverse_of_read_test_case(tmp_path):
    rng = np.random.default_rng(0)
    objects = []
    for i in range(40):
        mesh = MESH_NAMES[i % len(MESH_NAMES)]
        # What a file can hold: a rotation times the mesh's fitted P (2.obj's P is 4-digit rounded,
        # not quite orthonormal, so only such products come back exactly).
        rotation = random_rotation(rng) @ FIT[mesh]
        if i % 5 == 0:  # where Rx Ry Rz locks: B = +-pi/2
            rotation = rot_x(rng.uniform(-3, 3)) @ rot_y(math.pi / 2 * (-1) ** i) @ rot_z(rng.uniform(-3, 3)) @ FIT[mesh]
        objects.append(PlacedObject(f"object_{i}", mesh, UPSTREAM_COLORS[i % 10],
                                    tuple(float(v) for v in rng.uniform(-0.7, 0.7, 3)), rotation))
    path = write_test_case(objects, tmp_path / "case.txt", FIT)
    back = read_test_case(path, FIT)
    assert len(back) == len(objects)
    for a, b in zip(objects, back):
        assert (a.name, a.mesh, a.color_rgb, a.position) == (b.name, b.mesh, b.color_rgb, b.position)
        np.testing.assert_allclose(b.rotation, a.rotation, atol=1e-9)
    # Written again from what was read, it reads back the same.
    again = read_test_case(write_test_case(back, tmp_path / "again.txt", FIT), FIT)
    for a, b in zip(back, again):
        assert a.position == b.position
        np.testing.assert_allclose(b.rotation, a.rotation, atol=1e-12)
    for a, b, c in rng.uniform(-3, 3, size=(20, 3)):
        matrix = rot_x(a) @ rot_y(b / 2) @ rot_z(c)
        a2, b2, c2 = euler_xyz(matrix)
        np.testing.assert_allclose(rot_x(a2) @ rot_y(b2) @ rot_z(c2), matrix, atol=1e-12)


def test_write_test_case_refuses_what_read_test_case_would(tmp_path):
    good = PlacedObject("a", "4.obj", UPSTREAM_COLORS[0], (-0.5, 0.0, 0.025), np.eye(3))
    cases = [(PlacedObject("a", "5.obj", good.color_rgb, good.position, np.eye(3)), "no frame fit"),
             (PlacedObject("a", "4.obj", good.color_rgb, good.position, 2 * np.eye(3)), "not a 3x3 rotation"),
             (PlacedObject("a", "4.obj", good.color_rgb, good.position, -np.eye(3)), "not a 3x3 rotation"),
             (PlacedObject("a", "4.obj", (1.5, 0, 0), good.position, np.eye(3)), "colour must be in 0..1"),
             (PlacedObject("a", "4.obj", good.color_rgb, (math.nan, 0, 0), np.eye(3)), "position finite")]
    for obj, message in cases:
        with pytest.raises(ValueError, match=message):
            write_test_case([good, obj], tmp_path / "bad.txt", FIT)
    with pytest.raises(ValueError, match="at least one object"):
        write_test_case([], tmp_path / "bad.txt", FIT)
    assert not (tmp_path / "bad.txt").exists()


def test_shipped_packed_cases_are_the_scripts_output_and_resolve_by_name():
    names = [p.name for p in packed_test_cases()]
    assert len(names) == 7 and all(n.startswith("packed-") for n in names)
    assert {n.split("-")[1] for n in names} == set(FAMILIES)
    out = subprocess.run([sys.executable, str(REPO / "scripts" / "make_packed_cases.py"), "--check"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    for path in packed_test_cases():
        for name in (path.name, path.stem):
            assert resolve_test_case(name) == path
            assert resolve_test_case(name, shipped_test_case_roots()) == path.resolve()
        objects = parse_test_case(path.name)
        colours = [o.color_rgb for o in objects]
        assert len(set(colours)) == len(colours)
        assert all(WORKSPACE.contains_xy(*o.position[:2]) for o in objects)
    assert packed_cases_dir().parent.name == "vpg_sim_bridge"


@pytest.mark.slow
def test_a_built_wheel_carries_the_packed_cases(tmp_path):
    source = tmp_path / "vpg_sim_bridge"
    shutil.copytree(REPO / "src" / "vpg_sim_bridge", source,
                    ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    out = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                          "-w", str(tmp_path / "dist"), str(source)], capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    (wheel,) = (tmp_path / "dist").glob("vpg_sim_bridge-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        for path in packed_test_cases():
            assert archive.read(f"vpg_sim_bridge/packed_cases/{path.name}") == path.read_bytes()
