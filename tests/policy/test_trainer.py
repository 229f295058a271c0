"""Q-learning targets, the executed-pixel Huber loss and the baselines' labels on hand-made cases."""
import vpg_policy  # noqa: F401  first: it sets passive OpenMP waits before torch loads (5x on a shared CPU)
import numpy as np
import pytest
import torch

from vpg_policy.synthetic import block_scene, empty_scene
from vpg_policy.config import PolicyConfig
from vpg_perception.task import Primitive
from vpg_policy.records import Transition
from vpg_policy.trainer import Trainer, immediate_reward, pixel_huber_loss

PUSH, GRASP = Primitive.PUSH, Primitive.GRASP


def transition(primitive, success=False, change=False, rotation=3, row=100, col=120, seed=0):
    color, height, _ = block_scene(np.random.default_rng(seed))
    next_color, next_height = empty_scene() if change else (color, height)
    reward = 1.0 if primitive == GRASP and success else 0.5 if primitive == PUSH and change else 0.0
    return Transition(color, height, primitive, row, col, rotation, reward, success, change or success,
                      next_color, next_height)


@pytest.fixture(scope="module")
def trainer():
    return Trainer(PolicyConfig())


def test_paper_defaults():
    config = PolicyConfig()
    assert (config.num_rotations, config.discount, config.momentum, config.weight_decay) == (16, 0.5, 0.9, 2e-5)
    group = Trainer(config).optimizer.param_groups[0]
    assert (group["lr"], group["momentum"], group["weight_decay"]) == (config.learning_rate, 0.9, 2e-5)
    assert PolicyConfig(method="grasping-only").method == "grasping_only"
    with pytest.raises(ValueError, match="method"):
        PolicyConfig(method="greedy")


def test_vpg_targets(trainer):
    success = transition(GRASP, success=True)
    future = max(float(q.max()) for q in trainer.predict(success.next_color_hm, success.next_height_hm).values())
    assert trainer.label(success) == pytest.approx(1.0 + 0.5 * future)
    assert trainer.label(transition(GRASP)) == 0.0             # failed, nothing changed: no future
    push = transition(PUSH, change=True)
    future = max(float(q.max()) for q in trainer.predict(push.next_color_hm, push.next_height_hm).values())
    assert trainer.label(push) == pytest.approx(0.5 + 0.5 * future)
    assert trainer.label(transition(PUSH)) == 0.0
    assert immediate_reward(success) == 1.0 and immediate_reward(push) == 0.5


def test_baseline_labels():
    reactive = Trainer(PolicyConfig(method="reactive"))
    assert reactive.label(transition(PUSH, change=True)) == 1.0
    assert reactive.label(transition(PUSH)) == 0.0
    assert reactive.label(transition(GRASP, success=True)) == 1.0
    grasping = Trainer(PolicyConfig(method="grasping_only"))
    assert grasping.network.primitives == (GRASP,)
    assert grasping.label(transition(GRASP, success=True)) == 1.0 and grasping.label(transition(GRASP)) == 0.0
    with pytest.raises(ValueError, match="no network for primitive"):
        grasping.label(transition(PUSH, change=True))


def test_huber_loss_only_at_the_executed_pixel():
    maps = torch.zeros(2, 224, 224, requires_grad=True)
    with torch.no_grad():
        maps[0, 100, 120], maps[1, 100, 120] = 0.2, 3.0
    loss, q = pixel_huber_loss(maps, 100, 120, label=0.5)
    # Huber(0.3) = 0.5 * 0.09; Huber(2.5) = 2.5 - 0.5
    assert float(loss.detach()) == pytest.approx(0.045 + 2.0)
    loss.backward()
    grad = maps.grad.clone()
    assert grad[0, 100, 120] == pytest.approx(-0.3) and grad[1, 100, 120] == pytest.approx(1.0)
    grad[:, 100, 120] = 0
    assert float(grad.abs().max()) == 0.0


def test_grasps_train_both_symmetric_rotations(trainer):
    assert trainer.executed_rotations(transition(GRASP, rotation=3)) == [3, 11]
    assert trainer.executed_rotations(transition(GRASP, rotation=12)) == [12, 4]
    assert trainer.executed_rotations(transition(PUSH, rotation=12)) == [12]


def test_steps_move_q_towards_the_label_and_replay_runs():
    trainer = Trainer(PolicyConfig())
    sample = transition(GRASP)
    before = float(trainer.predict(sample.color_hm, sample.height_hm)[GRASP][sample.rotation, 100, 120])
    results = [trainer.train_step(transition(GRASP, seed=k)) for k in range(2)]
    results += [trainer.train_step(sample) for _ in range(8)]
    after = float(trainer.predict(sample.color_hm, sample.height_hm)[GRASP][sample.rotation, 100, 120])
    assert abs(after) < abs(before)
    assert results[0].replay_index is None and all(r.replay_index is not None for r in results[1:])
    assert trainer.iteration == 10 and len(trainer.replay) == 10
    with pytest.raises(ValueError, match="outside"):
        trainer.train_step(transition(GRASP, row=300))


def test_a_test_step_learns_the_executed_sample_only():
    # The original VPG backpropagates every test action but adds nothing to its replay.
    trainer = Trainer(PolicyConfig(seed=5))
    failed = transition(GRASP, success=False)
    before_q = None
    for _ in range(3):
        result = trainer.test_step(failed)
        before_q = result.predicted_q if before_q is None else before_q
    assert trainer.iteration == 0 and len(trainer.replay) == 0
    assert result.replay_index is None and result.replay_loss is None
    # The failed grasp's value moves towards its label (no reward, the scene unchanged).
    assert abs(result.predicted_q - result.label) < abs(before_q - result.label)
