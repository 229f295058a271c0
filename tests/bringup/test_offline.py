"""Offline training from bags: transitions rebuilt by heightmap stamp, split in time, scored."""
import argparse
import json
import math
import pathlib

import numpy as np
import pytest

from vpg_bringup.offline.bags import BagSample, load_bag, split_holdout
from vpg_bringup.offline.train import roc_auc


def test_roc_auc_ranks_outcomes():
    assert roc_auc([0.9, 0.8, 0.1], [True, True, False]) == 1.0
    assert roc_auc([0.1, 0.2, 0.9], [True, True, False]) == 0.0
    assert roc_auc([0.5, 0.5], [True, False]) == 0.5  # ties count half
    assert math.isnan(roc_auc([0.3, 0.4], [True, True]))


def test_holdout_is_the_end_of_each_bag():
    samples = [BagSample("b", i, None) for i in range(8)]
    train, held = split_holdout(samples, 0.25)
    assert [s.index for s in train] == list(range(6)) and [s.index for s in held] == [6, 7]
    with pytest.raises(ValueError, match="holdout"):
        split_holdout(samples, 1.0)


@pytest.fixture(scope="module")
def recorded_bag(tmp_path_factory):
    """Three actions of an in-process run recorded as the executor records a graph run."""
    from vpg_bringup.inprocess.cell import InProcessCell
    from vpg_bringup.episode import run_episode
    from vpg_bringup.inprocess.policy import InProcessPolicy
    from vpg_bringup.policy_settings import make_policy_config
    from vpg_bringup.inprocess.recording import InProcessRecorder
    path = tmp_path_factory.mktemp("bags") / "run.mcap"
    recorder = InProcessRecorder(path)
    steps = []

    def on_step(record, step, choice):
        recorder.write_step(step, choice)
        steps.append((step, choice))

    with InProcessCell() as cell:
        policy = InProcessPolicy(make_policy_config("vpg", 0, {"device": "cpu", "use_object_mask": True}))
        run_episode(cell, policy, "rec", 3, "", 2, explore=True, train=False, reset_weights=False, max_actions=3,
                    on_step=on_step)
    recorder.close()
    return path, steps


@pytest.mark.slow
def test_bag_transitions_carry_the_recorded_heightmaps(recorded_bag):
    path, steps = recorded_bag
    loaded = load_bag(path)
    assert loaded.missing == 0 and loaded.transitions == len(steps) == len(loaded.samples)
    for sample, (step, choice) in zip(loaded.samples, steps):
        t = sample.transition
        assert (t.primitive, t.row, t.col, t.rotation) == (choice.primitive, choice.row, choice.col, choice.rotation)
        assert (t.grasp_success, t.change_detected, t.reward) == (step.grasp_success, step.change_detected, step.reward)
        np.testing.assert_array_equal(t.color_hm, step.before.color)
        np.testing.assert_array_equal(t.height_hm, step.before.height)
        np.testing.assert_array_equal(t.next_height_hm, step.after.height)


@pytest.mark.slow
def test_offline_training_scores_before_and_after(recorded_bag, tmp_path):
    from vpg_bringup.train_cli import main
    path, steps = recorded_bag
    assert main(["--bags", str(path), "--holdout", "0.34", "--epochs", "1", "--object-mask",
                 "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "offline_metrics.json").read_text())
    assert summary["train_transitions"] == 2 and summary["held_out_transitions"] == 1
    assert summary["train_steps"] == 2
    for key in ("held_out_before", "held_out_after"):
        assert summary[key]["samples"] == 1 and math.isfinite(summary[key]["td_huber_loss"])
    from vpg_policy.checkpoint import read_checkpoint
    payload = read_checkpoint(tmp_path / "checkpoints" / "latest.pt")
    assert payload["iteration"] == 2 and payload["replay"] is None


def test_missing_bag_is_reported(tmp_path, capsys):
    from vpg_bringup.train_cli import main
    assert main(["--bags", str(tmp_path / "nope.mcap"), "--out", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_a_bag_of_runs_that_restart_the_clock_pairs_each_transition_with_its_own_run(tmp_path):
    # An in-process evaluation restarts simulated time at every run: the second run's heightmaps
    # repeat the first's stamps with other scenes.
    from vpg_bringup.episode import EpisodeStep
    from vpg_bringup.inprocess.recording import InProcessRecorder
    from vpg_perception.cell_config import Workspace
    from vpg_perception.heightmap import HeightmapData
    from vpg_perception.task import Primitive
    from vpg_policy.records import ActionChoice, ToolTarget
    workspace = Workspace(-0.724, -0.276, -0.224, 0.224, -0.0001, 0.4)

    def heightmap(stamp_ns, level):
        return HeightmapData(np.zeros((8, 8, 3), np.uint8), np.full((8, 8), level, np.float32), 0.056, workspace,
                             stamp_ns)

    choice = ActionChoice(int(Primitive.PUSH), 3, 4, 2, 0.785, ToolTarget(-0.5, 0.0, 0.02, 0.785, (1.0, 0.0, 0.0, 0.0)),
                          0.7, False, 0.2, 0.7)
    path = tmp_path / "two_runs.mcap"
    recorder = InProcessRecorder(path)
    for run in (1, 2):
        before = heightmap(10**9, 0.01 * run)
        for k in range(2):
            after = heightmap(10**9 * (k + 2), 0.01 * run + 0.001 * (k + 1))
            recorder.write_step(EpisodeStep(Primitive.PUSH, False, True, 0.5, 3, True, "", 0.0, before, after), choice)
            before = after
    recorder.close()
    loaded = load_bag(path)
    assert loaded.transitions == 4 and loaded.missing == 0 and loaded.heightmaps == 6
    levels = [(round(float(s.transition.height_hm.mean()), 4), round(float(s.transition.next_height_hm.mean()), 4))
              for s in loaded.samples]
    assert levels == [(0.01, 0.011), (0.011, 0.012), (0.02, 0.021), (0.021, 0.022)]
