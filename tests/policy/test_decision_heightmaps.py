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
