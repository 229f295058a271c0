"""One learner for several cells (issue 17): each cell's heightmaps stay apart, every sample
remembers its cell and the weights version that chose it, and the checkpoint keeps both."""
import numpy as np
import pytest
import torch

from vpg_perception.cell_config import Workspace
from vpg_policy.checkpoint import load_checkpoint, save_checkpoint
from vpg_policy.config import PolicyConfig
from vpg_policy.policy_core import PolicyCore, PolicyUnavailable
from vpg_policy.synthetic import block_scene
from vpg_policy.trainer import Trainer

WORKSPACE = Workspace.from_flat([-0.724, -0.276, -0.224, 0.224, -0.0001, 0.4])


def small_core(**kw):
    return PolicyCore(PolicyConfig(device="cpu", num_threads=1, seed=3), heightmap_size_px=64, **kw)


def scene(seed, size=64):
    color, height, _ = block_scene(np.random.default_rng(seed), margin_px=12, size=size)
    return color, height


def test_each_cell_decides_on_its_own_heightmap():
    core = small_core()
    (c1, h1), (c2, h2) = scene(0), scene(1)
    core.add_heightmap(10, c1, h1, WORKSPACE, 0.007, cell="cell_1")
    with pytest.raises(PolicyUnavailable, match="/cell_2/vpg/heightmap"):
        core.decide(False, (), 0.0, cell="cell_2")
    core.add_heightmap(20, c2, h2, WORKSPACE, 0.007, cell="cell_2")
    first = core.decide(False, (), 0.0, cell="cell_1")
    second = core.decide(False, (), 0.0, cell="cell_2")
    assert first.heightmap.stamp_ns == 10 and second.heightmap.stamp_ns == 20
    assert np.array_equal(second.heightmap.height, h2.astype(np.float32))
    # A stamp of one cell is not found in another's store.
    with pytest.raises(KeyError, match="of cell_1"):
        core.transition_from_stamps(20, 20, 1, 5, 5, 0, 0.0, False, False, cell="cell_1")


def test_samples_carry_their_cell_and_the_weights_version_that_chose_them(tmp_path):
    core = small_core()
    for step in range(3):
        for k, cell in enumerate(("cell_1", "cell_2")):
            color, height = scene(10 * step + k)
            before, after = 1000 * step + 2 * k + 1, 1000 * step + 2 * k + 2
            core.add_heightmap(before, color, height, WORKSPACE, 0.007, cell=cell)
            decision = core.decide(True, (), 0.0, cell=cell)
            assert decision.weights_version == core.iteration
            core.add_heightmap(after, color, height, WORKSPACE, 0.007, cell=cell)
            c = decision.choice
            sample = core.transition_from_stamps(before, after, c.primitive, c.row, c.col, c.rotation, 0.0, False,
                                                 False, cell=cell)
            assert (sample.cell, sample.weights_version) == (cell, decision.weights_version)
            core.train(sample)
    replay = core.trainer.replay
    assert replay.cell_counts() == {"cell_1": 3, "cell_2": 3}
    versions = [e.weights_version for e in replay.entries]
    assert versions == [0, 1, 2, 3, 4, 5]  # each decision saw the weights of every step before it
    path = save_checkpoint(core.trainer, tmp_path / "latest.pt")
    restored = Trainer(core.config, heightmap_size_px=64)
    load_checkpoint(restored, path, resume=True)
    assert [(e.cell, e.weights_version) for e in restored.replay.entries] == \
        [(e.cell, e.weights_version) for e in replay.entries]
    assert restored.replay.transition(3).cell == "cell_2"


def test_a_checkpoint_from_before_cells_loads_as_one_unnamed_cell(tmp_path):
    core = small_core()
    color, height = scene(5)
    core.add_heightmap(1, color, height, WORKSPACE, 0.007)
    c = core.decide(True, (), 0.0).choice
    core.train(core.transition_from_stamps(1, 1, c.primitive, c.row, c.col, c.rotation, 0.0, False, False))
    path = save_checkpoint(core.trainer, tmp_path / "old.pt")
    payload = torch.load(path, weights_only=True)
    del payload["replay"]["cells"], payload["replay"]["weights_versions"]
    from vpg_policy.checkpoint import payload_digest
    payload["sha256"] = payload_digest(payload)
    torch.save(payload, path)
    restored = Trainer(core.config, heightmap_size_px=64)
    load_checkpoint(restored, path, resume=True)
    assert [(e.cell, e.weights_version) for e in restored.replay.entries] == [("", -1)]


def test_transitions_rebuilt_from_another_learner_say_their_version_is_unknown():
    core = small_core()
    color, height = scene(7)
    core.add_heightmap(1, color, height, WORKSPACE, 0.007, cell="cell_1")
    core.add_heightmap(2, color, height, WORKSPACE, 0.007, cell="cell_1")
    sample = core.transition_from_stamps(1, 2, 1, 3, 3, 0, 0.0, False, False, cell="cell_1")
    assert sample.weights_version == -1  # no decision of this learner was made on stamp 1


def test_a_reset_from_one_cell_is_refused_while_the_learner_trains_for_several():
    from vpg_policy.policy_core import reset_refusal

    why = reset_refusal(["cell_1", "cell_2"], training=True)
    assert why is not None and "2 cells (cell_1, cell_2)" in why
    # Nothing is learnt in evaluation, and one cell's learner has no one else to lose.
    assert reset_refusal(["cell_1", "cell_2"], training=False) is None
    assert reset_refusal([""], training=True) is None
    assert reset_refusal(["cell_1"], training=True) is None
