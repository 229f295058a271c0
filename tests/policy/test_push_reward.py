"""The in-view push reward: a push that shoves objects out of the workspace earns nothing."""
import numpy as np
import pytest

from vpg_perception.task import Primitive
from vpg_policy.config import PolicyConfig
from vpg_policy.push_reward import lost_from_view, occupied_cells, workspace_empty
from vpg_policy.records import Transition
from vpg_policy.trainer import Trainer

SIZE = 32


def scene(*blocks):
    """Height map (m) with a 0.05 m tall 6 x 6 block at each (row, col)."""
    height = np.zeros((SIZE, SIZE), np.float32)
    for row, col in blocks:
        height[row:row + 6, col:col + 6] = 0.05
    return height


def push(before, after, changed=True):
    color = np.zeros((SIZE, SIZE, 3), np.uint8)
    return Transition(color_hm=color, height_hm=before, primitive=Primitive.PUSH, rotation=0, row=10, col=10,
                      grasp_success=False, change_detected=changed, reward=0.5 if changed else 0.0,
                      next_color_hm=color, next_height_hm=after)


def test_a_block_pushed_out_of_view_is_lost_and_one_moved_inside_is_not():
    before = scene((2, 2), (2, 20), (20, 2))
    assert occupied_cells(before, 0.01) == 3 * 36
    moved_inside = scene((2, 2), (2, 20), (24, 10))
    pushed_out = scene((2, 2), (2, 20))
    half_out = scene((2, 2), (2, 20), (20, 2))
    half_out[20:26, 2:5] = 0.0
    assert not lost_from_view(before, moved_inside, 0.01, 0.05)
    assert lost_from_view(before, pushed_out, 0.01, 0.05)
    assert lost_from_view(before, half_out, 0.01, 0.05)
    assert not lost_from_view(before, half_out, 0.01, 0.2)
    assert workspace_empty(np.zeros((SIZE, SIZE)), 0.01) and not workspace_empty(before, 0.01)


def label_of(transition, push_reward):
    config = PolicyConfig(method="vpg", push_reward=push_reward, num_rotations=4, device="cpu",
                          num_threads=1, seed=3)
    return Trainer(config, heightmap_size_px=SIZE).label(transition)


def test_in_view_pays_no_push_reward_for_emptying_the_workspace_and_the_paper_does():
    before = scene((2, 2))
    emptied = push(before, np.zeros((SIZE, SIZE), np.float32))
    assert label_of(emptied, "in_view") == 0.0
    # The paper's reward pays the change and bootstraps from the empty scene's value.
    assert label_of(emptied, "changed") >= 0.5


def test_in_view_pays_a_push_that_keeps_its_objects_like_the_paper():
    before = scene((2, 2), (20, 20))
    kept = push(before, scene((2, 8), (20, 20)))
    assert label_of(kept, "in_view") == pytest.approx(label_of(kept, "changed"))
    assert label_of(kept, "in_view") >= 0.5
    lost = push(before, scene((20, 20)))
    assert label_of(lost, "in_view") == pytest.approx(label_of(lost, "changed") - 0.5)


def test_an_unknown_push_reward_is_refused():
    with pytest.raises(ValueError, match="push_reward"):
        PolicyConfig(push_reward="sometimes")
