"""Checkpoints: atomic round trip that resumes training exactly; damaged, tampered, foreign and
wrong-architecture files are refused with a clear error."""
import vpg_policy  # noqa: F401  first: it sets passive OpenMP waits before torch loads (5x on a shared CPU)
import pathlib

import numpy as np
import pytest
import torch

from vpg_policy.synthetic import block_scene, empty_scene
from vpg_policy.checkpoint import CheckpointError, load_checkpoint, read_checkpoint, save_checkpoint, without_replay
from vpg_policy.config import PolicyConfig
from vpg_perception.task import Primitive
from vpg_policy.records import Transition
from vpg_policy.trainer import Trainer

PUSH, GRASP = Primitive.PUSH, Primitive.GRASP


def steps(trainer, n, seed=0):
    rng = np.random.default_rng(seed)
    for k in range(n):
        color, height, centre = block_scene(rng)
        success = k % 2 == 0
        nxt = empty_scene() if success else (color, height)
        primitive = GRASP if k % 3 else PUSH
        trainer.train_step(Transition(color, height, primitive, centre[0], centre[1], k % 16, float(success),
                                      success and primitive == GRASP, success, *nxt))


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    trainer = Trainer(PolicyConfig())
    steps(trainer, 4)
    path = save_checkpoint(trainer, tmp_path_factory.mktemp("ck") / "latest.pt")
    return trainer, path


def test_round_trip_resumes_exactly(saved):
    trainer, path = saved
    assert [p.name for p in path.parent.iterdir()] == ["latest.pt"]      # no temp file left behind
    restored = Trainer(PolicyConfig(seed=99))
    load_checkpoint(restored, path)
    assert restored.iteration == 4 and len(restored.replay) == 4
    for a, b in zip(trainer.network.state_dict().values(), restored.network.state_dict().values()):
        assert torch.equal(a, b)
    assert restored.replay.entries == trainer.replay.entries
    for frame, color in trainer.replay.colors.items():
        assert np.array_equal(restored.replay.colors[frame], color)
        assert np.array_equal(restored.replay.heights[frame], trainer.replay.heights[frame])
    assert restored.replay.heights[0].dtype == np.float16 and restored.replay.colors[0].dtype == np.uint8
    momentum = [s["momentum_buffer"] for s in trainer.optimizer.state.values()]
    assert all(torch.equal(a, s["momentum_buffer"]) for a, s in zip(momentum, restored.optimizer.state.values()))
    steps(trainer, 2, seed=5)
    steps(restored, 2, seed=5)
    for a, b in zip(trainer.network.state_dict().values(), restored.network.state_dict().values()):
        assert torch.allclose(a, b, atol=1e-6)
    save_checkpoint(trainer, path)          # overwriting in place works
    load_checkpoint(Trainer(PolicyConfig()), path, resume=False)


def test_tampered_damaged_and_foreign_files_are_refused(saved, tmp_path):
    _, path = saved
    payload = torch.load(path, weights_only=True)
    key = next(iter(payload["model"]))
    payload["model"][key] = payload["model"][key] + 0.01
    torch.save(payload, tmp_path / "edited.pt")
    with pytest.raises(CheckpointError, match="SHA-256"):
        load_checkpoint(Trainer(PolicyConfig()), tmp_path / "edited.pt")
    data = path.read_bytes()
    (tmp_path / "truncated.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="not a safe checkpoint: it is truncated or damaged"):
        load_checkpoint(Trainer(PolicyConfig()), tmp_path / "truncated.pt")
    flipped = bytearray(data)
    for k in range(1000, len(flipped), 997):
        flipped[k] ^= 0xFF
    (tmp_path / "flipped.pt").write_bytes(bytes(flipped))
    with pytest.raises(CheckpointError):
        load_checkpoint(Trainer(PolicyConfig()), tmp_path / "flipped.pt")
    torch.save({"format": "x", "code": pathlib.Path("/")}, tmp_path / "pickled.pt")   # not plain tensors
    with pytest.raises(CheckpointError, match="not a safe checkpoint: it is not made of plain tensors"):
        load_checkpoint(Trainer(PolicyConfig()), tmp_path / "pickled.pt")
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(Trainer(PolicyConfig()), tmp_path / "missing.pt")


def test_wrong_architecture_is_refused(saved):
    _, path = saved
    with pytest.raises(CheckpointError, match="grasping_only.*set network/method"):
        load_checkpoint(Trainer(PolicyConfig(method="grasping_only")), path)


def test_refusals_are_one_line_and_never_advise_loading_unsafely(saved, tmp_path):
    import os

    marker = tmp_path / "code-ran"

    class Exploit:
        def __reduce__(self):
            return os.system, (f"touch {marker}",)

    torch.save({"format": "vpg_policy.checkpoint/1", "model": Exploit()}, tmp_path / "poisoned.pt")
    data = saved[1].read_bytes()
    (tmp_path / "truncated.pt").write_bytes(data[: len(data) // 3])
    (tmp_path / "empty.pt").write_bytes(b"")
    (tmp_path / "folder.pt").mkdir()
    expected = {"poisoned.pt": "not a safe checkpoint", "truncated.pt": "not a safe checkpoint",
                "empty.pt": "not a safe checkpoint", "folder.pt": "is a directory"}
    for name, text in expected.items():
        with pytest.raises(CheckpointError) as refused:
            load_checkpoint(Trainer(PolicyConfig()), tmp_path / name)
        message = str(refused.value)
        assert text in message and str(tmp_path / name) in message, message
        assert "\n" not in message and "weights_only" not in message, message
    assert not marker.exists(), "the poisoned file's code ran"


def test_a_copy_without_replay_keeps_the_weights_and_verifies(saved, tmp_path):
    trainer, path = saved
    copy = without_replay(path, tmp_path / "weights" / "shipped.pt")
    payload = read_checkpoint(copy)  # its own digest checks out
    assert payload["replay"] is None and read_checkpoint(path)["replay"] is not None
    assert copy.stat().st_size < path.stat().st_size
    fresh = Trainer(PolicyConfig())
    load_checkpoint(fresh, copy)
    for name, value in trainer.network.state_dict().items():
        assert torch.equal(fresh.network.state_dict()[name], value)
    assert len(fresh.replay) == 0
