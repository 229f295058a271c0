"""Prioritised replay: surprise-ranked power-law draws, the opposite-outcome rule, the chosen
index is the one replayed (no off-by-one), compact shared frames."""
import numpy as np
import pytest

from vpg_policy.synthetic import block_scene
from vpg_perception.task import Primitive
from vpg_policy.records import Transition
from vpg_policy.replay import ReplayBuffer

PUSH, GRASP = Primitive.PUSH, Primitive.GRASP


def make(primitive, reward, row, scene):
    color, height = scene
    return Transition(color, height, primitive, row, 0, 0, reward, reward == 1.0, reward > 0, color, height)


def scenes(n):
    rng = np.random.default_rng(0)
    return [block_scene(rng)[:2] for _ in range(n)]


def test_sampling_favours_surprise():
    buffer = ReplayBuffer()
    frames = scenes(1)
    for k in range(20):
        buffer.add(make(GRASP, 0.0, row=k, scene=frames[0]), label=0.0, surprise=float(k))
    buffer.add(make(GRASP, 1.0, row=99, scene=frames[0]), label=1.0, surprise=0.0)   # the latest, excluded
    rng = np.random.default_rng(1)
    picks = [buffer.sample(GRASP, 1.0, rng) for _ in range(4000)]
    surprise = np.array([buffer.entries[i].surprise for i in picks])
    assert surprise.mean() > 11.0            # uniform would give 9.5; power law 2 gives about 12.7
    counts = np.bincount(picks, minlength=21)
    assert counts[19] > 5 * max(counts[0], 1) and counts[20] == 0
    # Surprise is updated in place and changes the ranking.
    buffer.update(0, label=0.0, surprise=100.0)
    picks = [buffer.sample(GRASP, 1.0, rng) for _ in range(2000)]
    assert np.bincount(picks, minlength=21)[0] > np.bincount(picks, minlength=21)[1]


def test_opposite_outcome_rule_and_no_off_by_one():
    buffer = ReplayBuffer()
    frames = scenes(4)
    buffer.add(make(GRASP, 1.0, row=10, scene=frames[0]), 1.0, 0.5)
    buffer.add(make(GRASP, 0.0, row=11, scene=frames[1]), 0.0, 0.5)
    buffer.add(make(PUSH, 0.5, row=12, scene=frames[2]), 0.5, 0.5)
    buffer.add(make(GRASP, 0.0, row=13, scene=frames[3]), 0.0, 0.5)
    rng = np.random.default_rng(0)
    # After a failed grasp only the successful one qualifies; the replayed sample is that very one.
    assert {buffer.sample(GRASP, 0.0, rng) for _ in range(50)} == {0}
    assert buffer.transition(0).row == 10 and buffer.transition(0).reward == 1.0
    assert buffer.sample(PUSH, 0.0, rng) == 2
    assert buffer.sample(PUSH, 0.5, rng) == 2       # no opposite outcome: any earlier push
    assert ReplayBuffer().sample(GRASP, 0.0, rng) is None


def test_frames_are_compact_shared_and_evicted():
    buffer = ReplayBuffer(capacity=3)
    frames = scenes(6)
    for k in range(5):
        color, height = frames[k]
        next_color, next_height = frames[k + 1]
        buffer.add(Transition(color, height, GRASP, k, 0, 0, 0.0, False, True, next_color, next_height), 0.0, 0.0)
    assert len(buffer) == 3
    assert buffer.entries[1].frame == buffer.entries[0].next_frame       # after(t) == before(t+1): stored once
    assert len(buffer.colors) == 4 and buffer.nbytes() == 4 * 224 * 224 * (3 + 2)
    restored = buffer.transition(2)
    np.testing.assert_array_equal(restored.color_hm, frames[4][0])
    np.testing.assert_allclose(restored.next_height_hm, frames[5][1], atol=1e-4)
    with pytest.raises(ValueError):
        ReplayBuffer(capacity=0)
