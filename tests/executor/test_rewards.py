"""Reward detection: grasp width, heightmap change band and count, Transition records."""
import numpy as np
import pytest

from vpg_executor import rewards


def heightmaps(changed_cells, delta):
    before = np.zeros((224, 224), np.float32)
    after = before.copy()
    after.flat[:changed_cells] = delta
    return before, after


@pytest.mark.parametrize("cells, delta, expected", [(301, 0.05, True), (300, 0.05, False), (1000, 0.005, False),
                                                    (1000, 0.35, False), (1000, 0.29, True)])
def test_change_needs_more_than_300_cells_between_1_and_30_cm(cells, delta, expected):
    before, after = heightmaps(cells, delta)
    assert rewards.change_detected(before, after, grasp_success=False)[0] is expected


def test_successful_grasp_counts_as_change_and_nan_is_ignored():
    before, after = heightmaps(0, 0.0)
    after[0, :50] = np.nan
    assert rewards.change_detected(before, after, grasp_success=True) == (True, 0)
    assert rewards.change_detected(before, after, grasp_success=False) == (False, 0)


def test_reward_values():
    assert rewards.reward("grasp", True, True) == 1.0
    assert rewards.reward("grasp", False, True) == 0.0
    assert rewards.reward("push", False, True) == 0.5
    assert rewards.reward("push", False, False) == 0.0
    with pytest.raises(ValueError, match="unknown primitive"):
        rewards.reward("poke", False, False)


def test_grasp_success_from_width():
    assert rewards.grasp_succeeded(0.05, 0.008)
    assert not rewards.grasp_succeeded(0.002, 0.008)


def test_transition_record():
    before, after = heightmaps(500, 0.04)
    t = rewards.score_primitive("push", 10, 20, 3, 0.39, False, 0.0, before, after, 1.5, 2.5)
    assert (t.reward, t.change_detected, t.changed_cells, t.gripper_width_m) == (0.5, True, 500, 0.0)
    assert (t.pixel_row, t.pixel_col, t.rotation_index, t.heightmap_after_stamp_s) == (10, 20, 3, 2.5)
    with pytest.raises(ValueError, match="differ in shape"):
        rewards.changed_cells(before, after[:10])
