"""The in-process training / evaluation path: the libraries wired without ROS, end to end."""
import json
import math

import numpy as np
import pytest

from vpg_bringup.episode import run_episode
from vpg_bringup.inprocess.cell import InProcessCell
from vpg_bringup.inprocess.policy import InProcessPolicy
from vpg_bringup.policy_settings import make_policy_config
from vpg_executor.step import PrimitiveRequest as CellAction
from vpg_perception.task import Primitive

PUSH, GRASP = Primitive.PUSH, Primitive.GRASP


@pytest.fixture(scope="module")
def cell():
    with InProcessCell() as c:
        yield c


@pytest.mark.slow
def test_grasp_on_a_lone_block_succeeds_and_clears_the_table(cell):
    assert cell.reset(1, "", 1) == 1  # seed 1: a block the RG2 holds all the way to the bin
    hm = cell.observe()
    rows, cols = np.nonzero(hm.height > 0.01)
    step = cell.step(CellAction(GRASP, int(rows.mean()), int(cols.mean()), 0, 0.0))
    assert step.ok, step.message
    assert step.grasp_success and step.change_detected and step.reward == 1.0
    assert step.objects_left == 0
    assert step.after.stamp_ns > step.before.stamp_ns
    # The executor's record of the step, stamped with the two heightmaps.
    assert step.score.heightmap_before_stamp_s == pytest.approx(step.before.stamp_ns * 1e-9)
    assert step.after.height.max() < 0.01


@pytest.mark.slow
def test_push_on_an_empty_table_changes_nothing(cell):
    cell.reset(0, "", 0)
    step = cell.step(CellAction(PUSH, 112, 112, 0, 0.0))
    assert step.ok, step.message
    assert not step.change_detected and step.reward == 0.0


@pytest.mark.slow
def test_same_seed_gives_the_same_transitions(cell):
    """Physics, rendering and the seeded network are deterministic: a repeated run is identical."""
    def run():
        policy = InProcessPolicy(make_policy_config("vpg", 3, {"device": "cpu", "use_object_mask": True}))
        steps = []
        run_episode(cell, policy, "t", 2, "", 5, explore=True, train=True, reset_weights=False, max_actions=2,
                    on_step=lambda rec, step, choice: steps.append(
                        (choice.primitive, choice.row, choice.col, choice.rotation, step.grasp_success,
                         step.change_detected, step.reward, float(step.before.height.sum()))))
        return steps, policy.trainer.iteration

    first, second = run(), run()
    assert first[1] == len(first[0]) > 0
    assert first == second


def _train(tmp_path, iterations, *extra):
    from vpg_bringup.train_cli import main
    return main(["--inprocess", "--iterations", str(iterations), "--objects", "2", "--out", str(tmp_path),
                 "--object-mask", "--checkpoint-every", "1", *extra])


@pytest.mark.slow
def test_train_writes_log_curve_checkpoint_and_resumes(tmp_path):
    assert _train(tmp_path, 2) == 0
    rows = [json.loads(line) for line in (tmp_path / "train_log.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [1, 2]
    assert (tmp_path / "train_curve.png").stat().st_size > 1000
    assert _train(tmp_path, 3) == 0  # picks up at iteration 2 from checkpoints/latest.pt
    rows = [json.loads(line) for line in (tmp_path / "train_log.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [1, 2, 3]
    assert rows[2]["episode"] > rows[1]["episode"]  # a resumed run starts a new scene
    assert all(math.isfinite(r["td_loss"]) for r in rows)
    from vpg_policy.checkpoint import read_checkpoint
    assert read_checkpoint(tmp_path / "checkpoints" / "latest.pt")["iteration"] == 3


@pytest.mark.slow
def test_train_push_reward_reaches_the_trainer_and_the_checkpoint(tmp_path):
    assert _train(tmp_path, 1, "--push-reward", "in_view") == 0
    assert json.loads((tmp_path / "train_config.json").read_text())["policy"]["push_reward"] == "in_view"
    from vpg_policy.checkpoint import read_checkpoint
    assert read_checkpoint(tmp_path / "checkpoints" / "latest.pt")["config"]["push_reward"] == "in_view"


@pytest.mark.slow
def test_evaluate_inprocess_reports_the_paper_metrics(tmp_path, capsys):
    from vpg_bringup.evaluate_cli import main
    from vpg_bringup.inprocess.policy import export_weights
    assert _train(tmp_path / "train", 1) == 0
    weights = export_weights(tmp_path / "train" / "checkpoints" / "latest.pt", tmp_path / "w.pt")
    assert weights.stat().st_size < 1_000_000  # no replay in shipped weights
    assert main(["--inprocess", "--weights", str(weights), "--random", "1", "--runs", "1",
                 "--max-no-change", "1", "--out", str(tmp_path / "eval"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    metrics = summary["scenarios"]["random-1"]
    assert metrics["runs"] == 1 and metrics["actions"] >= 1
    assert (tmp_path / "eval" / "evaluation.md").is_file()


def test_evaluate_inprocess_says_when_weights_are_missing(tmp_path, capsys):
    from vpg_bringup.evaluate_cli import main
    assert main(["--inprocess", "--weights", str(tmp_path / "none.pt"), "--random", "1"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_evaluate_inprocess_refuses_a_checkpoint_of_another_method(tmp_path, capsys):
    from vpg_bringup.evaluate_cli import main
    from vpg_policy.checkpoint import save_checkpoint
    from vpg_policy.trainer import Trainer
    path = save_checkpoint(Trainer(make_policy_config("grasping-only", 0, {"device": "cpu"})), tmp_path / "g.pt")
    assert main(["--inprocess", "--weights", str(path), "--method", "vpg", "--random", "1"]) == 2
    assert "grasping_only policy" in capsys.readouterr().err


def _grasp_highest(cell):
    """Reset to a seeded 3-object scene, grasp at its highest cell; what came out, exactly."""
    cell.reset(3, "", 7)
    hm = cell.observe()
    row, col = np.unravel_index(int(np.argmax(hm.height)), hm.height.shape)
    step = cell.step(CellAction(GRASP, int(row), int(col), 2, math.pi / 4))
    assert step.ok, step.message
    poses = np.array([[*s.position, *s.quaternion_xyzw] for s in cell.sim.object_states()])
    return step.grasp_success, step.gripper_width_m, step.after.stamp_ns, poses, step.after.height


@pytest.mark.slow
def test_a_restarted_clock_makes_a_run_independent_of_the_runs_before_it():
    with InProcessCell(restart_clock=True) as used:
        used.reset(4, "", 1)
        assert used.step(CellAction(PUSH, 112, 112, 0, 0.0)).ok  # simulated time moves on
        after_other_runs = _grasp_highest(used)
    with InProcessCell(restart_clock=True) as fresh:
        first_run = _grasp_highest(fresh)
    assert after_other_runs[:3] == first_run[:3]
    np.testing.assert_array_equal(after_other_runs[3], first_run[3])
    np.testing.assert_array_equal(after_other_runs[4], first_run[4])


@pytest.mark.slow
def test_a_packed_evaluation_run_is_reproducible_from_its_seed(tmp_path):
    """The same seed gives the same pack and, with guarded motions and the shipped policy, the same
    run to the action, the push and the newton."""
    from vpg_bringup.evaluate_cli import main
    reports = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        assert main(["--inprocess", "--scenario", "packed", "--runs", "1", "--seed", "7", "--out", str(out)]) == 0
        run = json.loads((out / "evaluation.json").read_text())["runs"]["packed"][0]
        reports.append({key: value for key, value in run.items() if key != "wall_time_s"})
    assert reports[0]["actions"] > 0 and reports[0]["num_objects"] > 1
    assert reports[0] == reports[1]
