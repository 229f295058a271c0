"""Runs one clearing-the-table episode through a live graph: reset -> (select -> execute)* -> record."""
from __future__ import annotations

import logging
import time

from vpg_bringup.episode import EpisodeTracker, RunRecord
from vpg_bringup.graph_client import GraphClient

log = logging.getLogger(__name__)


def run_episode(client: GraphClient, scenario: str, num_objects: int, test_case: str, seed: int,
                explore: bool, reset_weights: bool, max_no_change: int = 10,
                max_actions: int | None = None, on_step=None) -> RunRecord:
    """Testing (explore=False, reset_weights=True) or training (explore=True) run of one scene."""
    started = time.monotonic()
    if reset_weights:
        client.reset_weights()
    n = client.reset_scene(num_objects, test_case, seed)
    record = RunRecord(scenario=scenario, seed=seed, num_objects=n, objects_left=n)
    tracker = EpisodeTracker(record, max_no_change=max_no_change, max_actions=max_actions)
    # Every decision must see the scene as it is now: a heightmap rendered after the last change.
    fresh_after = client.sim_now_ns()
    while not tracker.done():
        response = client.select(explore=explore, fresh_after_ns=fresh_after)
        outcome = client.execute(response.action)
        finished = client.sim_now_ns()
        left = client.objects_left_after(finished)
        if left is not None:
            outcome.objects_left = left
        tracker.add(outcome)
        if on_step is not None:
            on_step(record, outcome)
        if not outcome.ok:
            log.warning("%s seed %d: action %d failed: %s", scenario, seed, record.actions, outcome.message)
        fresh_after = finished
    record.wall_time_s = time.monotonic() - started
    return record
