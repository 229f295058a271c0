"""A Transition comes back seconds after its decision: the decision's heightmap must still be there
to learn from, although the camera has filled the recent-heightmap ring many times since."""
import numpy as np
import pytest

from vpg_perception.cell_config import Workspace
from vpg_policy.config import PolicyConfig
from vpg_policy.policy_core import PolicyCore
from vpg_policy.synthetic import block_scene

WORKSPACE = Workspace.from_flat([-0.724, -0.276, -0.224, 0.224, -0.0001, 0.4])


def test_the_decision_heightmap_outlives_the_ring_and_others_do_not():
    core = PolicyCore(PolicyConfig(device="cpu", num_threads=1), buffer_size=2)
    color, height, _ = block_scene(np.random.default_rng(0))
    core.add_heightmap(1, color, height, WORKSPACE, 0.002)
    choice = core.decide(explore=False, allowed=(), max_age_s=0.0).choice
    for stamp in range(2, 40):  # the camera goes on while the arm moves
        core.add_heightmap(stamp, color, height, WORKSPACE, 0.002)
    sample = core.transition_from_stamps(1, 39, choice.primitive, choice.row, choice.col, choice.rotation, 0.0,
                                         False, False)
    assert sample.height_hm is not None
    with pytest.raises(KeyError, match="stamp 5 ns"):
        core.transition_from_stamps(5, 39, choice.primitive, choice.row, choice.col, choice.rotation, 0.0, False,
                                    False)


def test_a_transition_waits_for_an_after_heightmap_still_on_its_way():
    import threading
    core = PolicyCore(PolicyConfig(device="cpu", num_threads=1), buffer_size=4)
    color, height, _ = block_scene(np.random.default_rng(1))
    core.add_heightmap(1, color, height, WORKSPACE, 0.002)
    choice = core.decide(explore=False, allowed=(), max_age_s=0.0).choice
    samples = []
    waiter = threading.Thread(target=lambda: samples.append(core.transition_from_stamps(
        1, 2, choice.primitive, choice.row, choice.col, choice.rotation, 0.0, False, False, wait_s=60.0)))
    waiter.start()
    core.add_heightmap(2, color, height, WORKSPACE, 0.002)  # the Transition came first, then this
    waiter.join(timeout=60.0)
    assert len(samples) == 1


def test_a_before_frame_the_ring_dropped_is_stood_in_for_by_the_decisions_heightmap():
    # The executor missed the decision's frame and sent its own latest as "before" (stamp 3); by the
    # time the transition comes, the ring has dropped it. The decision's heightmap (stamp 1) shows
    # the same scene, and the sample is learnt from it with the version that chose it.
    core = PolicyCore(PolicyConfig(device="cpu", num_threads=1), buffer_size=2)
    color, height, _ = block_scene(np.random.default_rng(2))
    core.add_heightmap(1, color, height, WORKSPACE, 0.002)
    decision = core.decide(explore=False, allowed=(), max_age_s=0.0)
    choice = decision.choice
    for stamp in range(2, 40):
        core.add_heightmap(stamp, color, height, WORKSPACE, 0.002)
    args = (choice.primitive, choice.row, choice.col, choice.rotation, 0.0, False, False)
    sample = core.transition_from_stamps(3, 39, *args, decided_on_ns=1)
    assert np.array_equal(sample.height_hm, decision.heightmap.height)
    assert sample.weights_version == decision.weights_version
    # A stamp that no decision here made stands in for nothing.
    with pytest.raises(KeyError, match="before stamp 3 ns"):
        core.transition_from_stamps(3, 39, *args, decided_on_ns=7)


def test_frames_a_queued_transition_names_outlive_the_ring_until_it_is_rebuilt():
    # The learner is busy with a training step when a Transition comes: before it rebuilds the
    # sample the camera has run on far past the ring, the "after" frame arriving only after the
    # Transition. Held frames survive; once rebuilt they are let go.
    core = PolicyCore(PolicyConfig(device="cpu", num_threads=1), buffer_size=2)
    color, height, _ = block_scene(np.random.default_rng(3))
    core.add_heightmap(1, color, height, WORKSPACE, 0.002)
    choice = core.decide(explore=False, allowed=(), max_age_s=0.0).choice
    for stamp in range(2, 10):
        core.add_heightmap(stamp, color, height, WORKSPACE, 0.002)
    core.hold_for_transition(5, 12, decided_on_ns=1)  # 5: the executor's before, gone from the ring
    core.hold_for_transition(12, 14)  # the next transition starts from the same frame
    after = color.copy()
    after[0, 0] = 255
    for stamp in range(10, 40):
        core.add_heightmap(stamp, after if stamp == 12 else color, height, WORKSPACE, 0.002)
    args = (choice.primitive, choice.row, choice.col, choice.rotation, 0.0, False, False)
    sample = core.transition_from_stamps(5, 12, *args, decided_on_ns=1)
    assert np.array_equal(sample.next_color_hm, after)
    assert core.transition_from_stamps(12, 14, *args).color_hm[0, 0].tolist() == [255, 255, 255]
    assert core.cells[""].held == {}
    with pytest.raises(KeyError, match="before stamp 12 ns"):
        core.transition_from_stamps(12, 14, *args)
