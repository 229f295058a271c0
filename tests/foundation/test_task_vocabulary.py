"""The task's vocabulary is defined once and matches the messages the nodes exchange."""
import pytest

from vpg_perception import task
from vpg_perception.task import Primitive


def test_primitive_numbers_are_the_action_message_constants():
    from vpg_interfaces.msg import Action
    assert (Primitive.PUSH, Primitive.GRASP) == (Action.PUSH, Action.GRASP)
    assert Primitive.parse(Action.GRASP) is Primitive.GRASP


@pytest.mark.parametrize("value, expected", [("push", Primitive.PUSH), ("GRASP", Primitive.GRASP), (0, Primitive.PUSH),
                                             (1, Primitive.GRASP)])
def test_primitive_parses_names_and_message_numbers(value, expected):
    assert Primitive.parse(value) is expected


@pytest.mark.parametrize("value", ["poke", 2, None])
def test_an_unknown_primitive_is_refused_with_the_choices(value):
    with pytest.raises(ValueError, match="push"):
        Primitive.parse(value)


def test_rewards_are_the_papers_and_shared_by_executor_and_learner():
    from vpg_executor import rewards
    from vpg_policy.records import Transition
    from vpg_policy.trainer import immediate_reward
    import numpy as np
    assert task.reward(Primitive.GRASP, True, True) == task.GRASP_REWARD == 1.0
    assert task.reward(Primitive.PUSH, False, True) == task.PUSH_REWARD == 0.5
    assert task.reward(Primitive.GRASP, False, True) == task.reward(Primitive.PUSH, False, False) == 0.0
    assert rewards.reward is task.reward
    hm, color = np.zeros((4, 4), np.float32), np.zeros((4, 4, 3), np.uint8)
    for primitive, success, change in [(Primitive.GRASP, True, True), (Primitive.PUSH, False, True),
                                       (Primitive.PUSH, False, False), (Primitive.GRASP, False, False)]:
        sample = Transition(color, hm, primitive, 0, 0, 0, 0.0, success, change, color, hm)
        assert immediate_reward(sample) == task.reward(primitive, success, change)
