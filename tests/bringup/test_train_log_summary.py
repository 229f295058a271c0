"""The training-log summary counts grasps, pushes and push-then-grasp per scene kind and phase."""
import json

import pytest

from vpg_bringup.train_log_summary import main, phase_counts, summary_rows


def row(iteration, episode, primitive, success=False, changed=False, explored=False, scenario="packed"):
    return {"iteration": iteration, "episode": episode, "primitive": primitive, "grasp_success": success,
            "change_detected": changed, "explored": explored, "scenario": scenario}


ROWS = [row(1, 0, 0, changed=True), row(2, 0, 1, success=True),        # push then held grasp
        row(3, 0, 0, explored=True), row(4, 1, 1, success=False),       # a push ends episode 0: not after it
        row(5, 2, 1, success=True, scenario="random"), row(6, 2, 0, changed=True, scenario="random")]


def test_a_grasp_counts_after_a_push_only_in_the_same_episode():
    counts = phase_counts(ROWS, "packed", 1, None)
    assert (counts.grasps, counts.held) == (2, 1)
    assert (counts.pushes, counts.greedy_pushes, counts.pushes_changed) == (2, 1, 1)
    assert (counts.grasps_after_push, counts.held_after_push) == (1, 1)
    assert phase_counts(ROWS, "random", 1, None).grasps_after_push == 0


def test_phases_split_the_iterations_and_each_scene_kind_gets_a_row():
    lines = summary_rows(ROWS, [2])
    assert "grasp success 1-2" in lines[0] and "grasp success 3-6" in lines[0]
    packed = next(line for line in lines if line.startswith("| packed"))
    assert "100 % (1/1)" in packed and "0 % (0/1)" in packed  # phase 1: held; phase 2: the failed one
    assert "| 1 (0) |" in packed  # one push after iteration 2, explored
    random = next(line for line in lines if line.startswith("| random"))
    assert random.startswith("| random | 2 |")


def test_the_command_prints_the_table_and_refuses_a_missing_log(tmp_path, capsys):
    log = tmp_path / "train_log.jsonl"
    log.write_text("".join(json.dumps(r) + "\n" for r in ROWS))
    assert main([str(log), "--phases", "2"]) == 0
    assert "| packed | 4 |" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main([str(tmp_path / "missing.jsonl")])
    assert "no such file" in capsys.readouterr().err
