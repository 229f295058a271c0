"""The run-ending rule and the paper's metrics, on hand-made runs."""
import pytest

from vpg_bringup.episode import EpisodeStep, EpisodeTracker, RunRecord
from vpg_bringup.evaluation import markdown_table, scenario_metrics
from vpg_perception.task import Primitive

PUSH, GRASP = Primitive.PUSH, Primitive.GRASP


def run(n, outcomes, **kw):
    tracker = EpisodeTracker(RunRecord("s", 0, n, objects_left=n), **kw)
    for primitive, success, change in outcomes:
        if tracker.done():
            break
        tracker.add(EpisodeStep(primitive, success, change, 1.0 if success else 0.0))
    tracker.done()
    return tracker.record


def test_run_completes_when_grasps_reach_object_count():
    record = run(2, [(PUSH, False, True), (GRASP, True, True), (GRASP, False, False), (GRASP, True, True),
                     (GRASP, True, True)])
    assert record.complete and record.actions == 4 and record.grasp_attempts == 3
    assert record.end_reason == "cleared"


def test_run_fails_after_more_than_ten_consecutive_no_change_actions():
    record = run(3, [(GRASP, True, True)] + [(PUSH, False, False)] * 20)
    assert not record.complete
    assert record.actions == 1 + 11
    assert "consecutive" in record.end_reason


def test_a_change_resets_the_no_change_counter():
    outcomes = ([(PUSH, False, False)] * 10 + [(PUSH, False, True)]) * 2 + [(GRASP, True, True)]
    record = run(1, outcomes, max_actions=100)
    assert record.complete and record.actions == 23


def test_metrics_follow_the_original_evaluate_py():
    complete_a = RunRecord("s", 0, 4, actions=5, grasp_attempts=5, grasp_successes=4)
    complete_b = RunRecord("s", 1, 4, actions=8, grasp_attempts=6, grasp_successes=4)
    failed = RunRecord("s", 2, 4, actions=30, grasp_attempts=20, grasp_successes=1)
    m = scenario_metrics("s", [complete_a, complete_b, failed])
    assert m.completion == pytest.approx(100 * 2 / 3)
    assert m.grasp_success == pytest.approx(100 * (4 / 5 + 4 / 6) / 2)
    assert m.action_efficiency == pytest.approx(100 * (4 / 5 + 4 / 8) / 2)
    assert m.grasp_attempts == 31 and m.actions == 43
    assert "| vpg | s | 3 | 66.7 |" in markdown_table([("vpg", m)])


def test_no_complete_runs_give_zero_rates_not_errors():
    m = scenario_metrics("s", [RunRecord("s", 0, 3, actions=11, grasp_attempts=2)])
    assert (m.completion, m.grasp_success, m.action_efficiency) == (0.0, 0.0, 0.0)
    # The table shows no figure rather than a 0 that reads as every grasp failed.
    assert "| vpg | s | 1 | 0.0 | - | - | 0.0 | - |" in markdown_table([("vpg", m)])


def test_action_cap_ends_a_run_that_keeps_changing_things():
    record = run(1, [(PUSH, False, True)] * 50)
    assert record.actions == 15 and "cap" in record.end_reason


def test_push_then_grasp_success_counts_only_grasps_right_after_a_push():
    record = run(3, [(PUSH, False, True), (GRASP, True, True), (GRASP, False, False), (PUSH, False, True),
                     (GRASP, False, False), (PUSH, False, True), (PUSH, False, True), (GRASP, True, True),
                     (GRASP, True, True)])
    assert record.complete and record.pushes == 4
    assert (record.grasps_after_push, record.grasp_successes_after_push) == (3, 2)
    m = scenario_metrics("s", [record, run(1, [(GRASP, True, True)])])
    assert m.pushes_per_run == 2.0 and m.grasps_after_push == 3
    assert m.push_then_grasp_success == pytest.approx(100 * 2 / 3)
    assert "| 2.0 | 66.7 |" in markdown_table([("vpg", m)])
    assert scenario_metrics("s", [run(1, [(GRASP, True, True)])]).push_then_grasp_success is None
