"""The in-process path and the node graph give the same transitions for the same seed and weights."""
import pathlib

import pytest

from vpg_bringup.inprocess.compare import agree, graph_steps, inprocess_steps

REPO = pathlib.Path(__file__).resolve().parents[2]
# A checkpoint whose first choice in this scene is decisive. The two paths' first heightmaps differ
# in a few cells by sub-millimetre settling, so a policy with two near-equal best actions (the
# 2026-12-17 shipped weights pick (139, 140) in-process and (68, 163) in the graph, both held)
# tests its own tie, not the paths.
WEIGHTS = REPO / "weights" / "vpg_iter100.pt"


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(420)
@pytest.mark.skipif(not WEIGHTS.is_file(), reason="needs the shipped weights/vpg_iter100.pt")
def test_graph_and_inprocess_agree_on_a_seeded_scene():
    """The first transition of a seeded scene agrees (action and outcome). Later ones may not: the
    graph's arm starts each trajectory when the message arrives, a few simulated milliseconds off
    the in-process start, and contact-rich physics amplifies that (docs/results.md shows a run)."""
    ours = inprocess_steps(WEIGHTS, "vpg", num_objects=3, seed=0, steps=1)
    theirs = graph_steps(WEIGHTS, "vpg", num_objects=3, seed=0, steps=1)
    assert len(ours) == len(theirs) == 1
    assert agree(ours[0], theirs[0]), f"in-process {ours[0]} vs graph {theirs[0]}"
