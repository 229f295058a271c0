"""Scene requests are checked whole before anything changes: test-case paths under the configured
roots only, every line of a file (mesh, finite numbers, colours, coordinates, angles), the object
count, the seed; a refused request leaves the cell's scene as it was. No processes here: the node
round trips are in test_sim_reset_hardening.py."""
import math
import os
import pathlib

import numpy as np
import pytest

from vpg_perception.cell_config import load_cell_config
from vpg_sim_bridge.scenes import DEFAULT_MAX_OBJECTS, plan_scene
from vpg_sim_bridge.test_cases import (TestCaseError, load_frame_fit, read_test_case, resolve_test_case,
                                       shipped_test_case_roots, test_cases_dir)
from conftest import CONFIG
from sim_fixtures import cell, lone_cube_case  # noqa: F401 (fixtures)

WORKSPACE = load_cell_config(CONFIG / "sim_cell.yaml").workspace
CUBE = "4.obj 0.35 0.63 0.31 -0.5 0.0 0.025 0 0 0"
FIT = load_frame_fit()


@pytest.fixture
def root(tmp_path):
    folder = tmp_path / "cases"
    folder.mkdir()
    (folder / "cube.txt").write_text(CUBE + "\n")
    return folder


def roots(extra):
    return shipped_test_case_roots() + [extra]


def test_paths_resolve_under_the_roots_only(root, tmp_path):
    assert resolve_test_case("test-10-obj-00", roots(root)) == (test_cases_dir() / "test-10-obj-00.txt").resolve()
    assert resolve_test_case("cube.txt", roots(root)) == (root / "cube.txt").resolve()
    assert resolve_test_case(str(root / "cube.txt"), roots(root)) == (root / "cube.txt").resolve()
    (tmp_path / "outside.txt").write_text(CUBE + "\n")
    (root / "link.txt").symlink_to(tmp_path / "outside.txt")
    (root / "passwd").symlink_to("/etc/passwd")
    for name in ("../../etc/passwd", "/etc/passwd", str(tmp_path / "outside.txt"), "../outside.txt", "link.txt",
                 "passwd", str(root / ".." / "outside.txt")):
        with pytest.raises(TestCaseError, match="outside the test-case roots.*test_case_roots"):
            resolve_test_case(name, roots(root))
    # Without the extra root the temp folder is outside too.
    with pytest.raises(TestCaseError, match="outside the test-case roots"):
        resolve_test_case(str(root / "cube.txt"), shipped_test_case_roots())
    with pytest.raises(FileNotFoundError, match="missing.txt not found under the test-case roots"):
        resolve_test_case("missing.txt", roots(root))
    (root / "sub").mkdir()
    with pytest.raises(TestCaseError, match="is a directory"):
        resolve_test_case(str(root / "sub"), roots(root))
    with pytest.raises(TestCaseError, match="test_case is empty"):
        resolve_test_case(" ", roots(root))


def test_only_regular_small_text_files_are_read(root):
    os.mkfifo(root / "fifo.txt")  # opening it for reading would wait for a writer
    with pytest.raises(TestCaseError, match="not a regular file"):
        read_test_case(resolve_test_case("fifo.txt", roots(root)), FIT, DEFAULT_MAX_OBJECTS)
    (root / "big.txt").write_text(CUBE + " " * 200_000 + "\n")
    with pytest.raises(TestCaseError, match="bytes; at most"):
        read_test_case(root / "big.txt", FIT, DEFAULT_MAX_OBJECTS)
    (root / "binary.txt").write_bytes(b"4.obj \xff\xfe\n")
    with pytest.raises(TestCaseError, match="not a text file"):
        read_test_case(root / "binary.txt", FIT, DEFAULT_MAX_OBJECTS)


@pytest.mark.parametrize("text, message", [
    ("", "holds no objects"),
    ("\n  \n", "holds no objects"),
    ((CUBE + "\n") * 61, "61 object lines; at most max_objects = 60"),
    (CUBE + "\n9.obj 0.1 0.1 0.1 -0.5 0 0.025 0 0 0\n", "line 2: mesh '9.obj' is not a block of the set"),
    ("../../blocks/4.obj 0.1 0.1 0.1 -0.5 0 0.025 0 0 0\n", "line 1: mesh '../../blocks/4.obj' is not a block"),
    ("4.obj 0.1 0.1 0.1 -0.5 0 0.025 0 0\n", "line 1: expected 10 fields"),
    ("4.obj 0.1 0.1 0.1 nan 0 0.025 0 0 0\n", "line 1: position X = nan is not a finite number"),
    ("4.obj 0.1 0.1 0.1 -0.5 inf 0.025 0 0 0\n", "line 1: position Y = inf is not a finite number"),
    ("4.obj 0.1 0.1 0.1 1e30 0 0.025 0 0 0\n", r"line 1: position X = 1e\+30 m is beyond"),
    ("4.obj 0.1 0.1 0.1 -0.5 0 0.025 0 1e30 0\n", r"line 1: angle B = 1e\+30 is outside \+-2 pi"),
    ("4.obj 0.1 0.1 0.1 -0.5 0 0.025 0 0 NaN\n", "line 1: angle C = NaN is not a finite number"),
    ("4.obj 0.1 2 0.1 -0.5 0 0.025 0 0 0\n", "line 1: colour G = 2 is outside 0..1"),
    ("4.obj 0.1 0.1 x -0.5 0 0.025 0 0 0\n", "line 1: colour B = 'x' is not a number"),
])
def test_a_bad_file_is_refused_naming_the_line_and_field(root, text, message):
    (root / "bad.txt").write_text(text)
    with pytest.raises(TestCaseError, match=message):
        plan_scene(WORKSPACE, 0, "bad.txt", 0, roots=roots(root), frame_fit=FIT)


def test_placement_checks_use_the_workspace(root):
    # Parked (off the workspace, as upstream files park fallen objects hundreds of metres down) are
    # left out; a file with nothing in the workspace, or an object floating above it, is refused.
    (root / "parked.txt").write_text("4.obj 0.1 0.1 0.1 -0.9 0 0.025 0 0 0\n4.obj 0.1 0.1 0.1 -0.5 0 -700 0 0 0\n")
    with pytest.raises(TestCaseError, match="none of its 2 objects is in the workspace"):
        plan_scene(WORKSPACE, 0, "parked.txt", 0, roots=roots(root), frame_fit=FIT)
    (root / "float.txt").write_text(CUBE + "\n4.obj 0.1 0.1 0.1 -0.5 0.1 5 0 0 0\n")
    with pytest.raises(TestCaseError, match="line 2: position Z = 5 m is above the workspace top"):
        plan_scene(WORKSPACE, 0, "float.txt", 0, roots=roots(root), frame_fit=FIT)
    (root / "mixed.txt").write_text(CUBE + "\n4.obj 0.1 0.1 0.1 -0.9 0 0.025 0 0 0\n")
    plan = plan_scene(WORKSPACE, 0, "mixed.txt", 0, roots=roots(root), frame_fit=FIT)
    assert [o.name for o in plan.objects] == ["object_0"] and not plan.dropped
    assert "1 objects placed, 1 parked" in plan.description


def test_every_shipped_case_passes_the_checks():
    counts = [len(plan_scene(WORKSPACE, 0, path.name, 0, roots=shipped_test_case_roots(), frame_fit=FIT).objects)
              for path in sorted(test_cases_dir().glob("test-10-obj-*.txt"))]
    assert counts == [4, 5, 3, 5, 5, 6, 3, 6, 6, 5, 4]  # test_cases_summary.txt


@pytest.mark.parametrize("num_objects, seed, message", [
    (100000, 0, r"num_objects must be in 0\.\.60 \(max_objects\), got 100000"),
    (61, 0, "num_objects must be in 0..60"),
    (5, -1, r"seed must be an integer in 0\.\.2\^63-1, got -1"),
    (5, 2**63, "seed must be an integer"),
    (5, 1.5, "seed must be an integer"),
])
def test_random_drop_requests_are_bounded(num_objects, seed, message):
    with pytest.raises(ValueError, match=message):
        plan_scene(WORKSPACE, num_objects, None, seed)


def test_max_objects_is_the_bound():
    assert len(plan_scene(WORKSPACE, 12, None, 1, max_objects=12).objects) == 12
    with pytest.raises(ValueError, match=r"0\.\.11 \(max_objects\)"):
        plan_scene(WORKSPACE, 12, None, 1, max_objects=11)
    with pytest.raises(ValueError, match="max_objects must be an integer >= 1"):
        plan_scene(WORKSPACE, 1, None, 1, max_objects=0)


def test_a_refused_reset_keeps_the_scene(cell, lone_cube_case, tmp_path):
    assert cell.reset_scene(test_case=str(lone_cube_case)) == 1
    before = cell.object_states()
    bad = tmp_path / "bad.txt"
    for text in ("", "4.obj 0.1 0.1 0.1 nan 0 0.025 0 0 0\n", "7.obj 0.1 0.1 0.1 -0.5 0 0.025 0 0 0\n" * 61,
                 "9.obj 0.1 0.1 0.1 -0.5 0 0.025 0 0 0\n"):
        bad.write_text(text)
        with pytest.raises(ValueError):
            cell.reset_scene(test_case=str(bad))
    for request in ({"test_case": str(tmp_path / "missing.txt")}, {"test_case": str(tmp_path)},
                    {"num_objects": 100000}, {"num_objects": 3, "seed": -5}):
        with pytest.raises((OSError, ValueError)):
            cell.reset_scene(**request)
    after = cell.object_states()
    assert [(s.name, s.mesh) for s in after] == [(s.name, s.mesh) for s in before]
    np.testing.assert_allclose([s.position for s in after], [s.position for s in before], atol=1e-6)
    assert math.isclose(cell.objects_in_workspace(), 1)
    assert pathlib.Path(lone_cube_case).is_file()


def test_a_queued_reset_answers_by_its_deadline_and_a_late_one_never_runs():
    sim_node = pytest.importorskip("vpg_sim_bridge.sim_node")
    import threading
    plan = plan_scene(WORKSPACE, 2, None, 1)
    stopping = threading.Event()

    built = []
    reset = sim_node.QueuedReset(plan, lambda p: built.append(p) or 2)
    reset.run()
    reset.wait(5.0, stopping)
    assert reset.answer(5.0, False) == (True, "2 random objects, seed 1", 2)

    # The main thread never got to it: dropped at the deadline, and skipped when it comes round.
    late = sim_node.QueuedReset(plan, lambda p: built.append(p) or 2)
    late.wait(0.01, stopping)
    ok, message, count = late.answer(0.01, False)
    assert not ok and count is None and "not started within reset_timeout_s = 0.01 s" in message
    late.run()
    assert len(built) == 1

    # Started but not finished by the deadline: said so, and the build still completes.
    release = threading.Event()
    slow = sim_node.QueuedReset(plan, lambda p: release.wait() and 2)
    worker = threading.Thread(target=slow.run)
    worker.start()
    while not slow._started:
        release.wait(0.001)
    slow.wait(0.01, stopping)
    ok, message, _ = slow.answer(0.01, False)
    assert not ok and "still running after reset_timeout_s" in message
    release.set()
    worker.join(10.0)
    assert slow.count == 2

    stopping.set()
    stopped = sim_node.QueuedReset(plan, lambda p: 2)
    stopped.wait(30.0, stopping)
    assert stopped.answer(30.0, True)[1] == "sim_node is shutting down; the scene is unchanged"

    failing = sim_node.QueuedReset(plan, lambda p: (_ for _ in ()).throw(OSError("mesh file unreadable")))
    failing.run()
    assert failing.answer(1.0, False) == (False, "reset failed: mesh file unreadable", None)
