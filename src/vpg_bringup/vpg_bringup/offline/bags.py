"""Training samples from recorded bags: /vpg/transitions joined with /vpg/heightmap by stamp.

A Transition message carries the stamps of the heightmaps before and after its action (the
executor's, or ``inprocess_recording``'s); each is looked up among the bag's Heightmap messages
(their header stamp is the source images' stamp). This module is the message edge of offline
training: it decodes CDR with rclpy and hands on ``vpg_policy.records.Transition`` records.
"""
from __future__ import annotations

import dataclasses
import logging
import pathlib
from typing import Iterable

LOG = logging.getLogger(__name__)
HEIGHTMAP_TOPIC = "/vpg/heightmap"
TRANSITION_TOPIC = "/vpg/transitions"


@dataclasses.dataclass
class BagSample:
    """One rebuilt sample: where it came from (bag, order in it) and the policy's Transition."""

    bag: str
    index: int
    transition: object


@dataclasses.dataclass
class BagLoad:
    samples: list[BagSample]
    heightmaps: int
    transitions: int
    missing: int
    """Transitions dropped because a heightmap with their before/after stamp is not in the bag."""


def load_bag(path: pathlib.Path) -> BagLoad:
    """Every transition of ``path`` whose two heightmaps are in it (a killed bag reads up to its last chunk)."""
    from rclpy.serialization import deserialize_message
    from vpg_executor.recorder import read_messages
    from vpg_interfaces.msg import Heightmap, Transition as TransitionMsg
    from vpg_perception.ros_conversions import msg_to_heightmap, stamp_to_ns
    from vpg_policy.records import Transition

    path = pathlib.Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"bag {path} does not exist")
    # A bag of several in-process runs repeats stamps (each run restarts the simulated clock), so a
    # Transition takes the heightmaps with its stamps that were written before it (the recorders
    # write the heightmap after an action before its Transition); one whose heightmap comes later
    # takes the last with that stamp in the bag.
    heightmaps, count = {}, 0
    resolved, deferred = [], []
    for record in read_messages(path):
        if record.topic == HEIGHTMAP_TOPIC:
            data = msg_to_heightmap(deserialize_message(record.data, Heightmap))
            heightmaps[data.stamp_ns] = data
            count += 1
        elif record.topic == TRANSITION_TOPIC:
            msg = deserialize_message(record.data, TransitionMsg)
            pair = (heightmaps.get(stamp_to_ns(msg.heightmap_before_stamp)),
                    heightmaps.get(stamp_to_ns(msg.heightmap_after_stamp)))
            resolved.append([msg, *pair])
            if None in pair:
                deferred.append(resolved[-1])
    for entry in deferred:
        msg = entry[0]
        entry[1] = entry[1] or heightmaps.get(stamp_to_ns(msg.heightmap_before_stamp))
        entry[2] = entry[2] or heightmaps.get(stamp_to_ns(msg.heightmap_after_stamp))
    samples, missing = [], 0
    for msg, before, after in resolved:
        if before is None or after is None:
            missing += 1
            continue
        a = msg.action
        samples.append(BagSample(str(path), len(samples), Transition(
            before.color, before.height, int(a.primitive), int(a.pixel_row), int(a.pixel_col), int(a.rotation_index),
            float(msg.reward), bool(msg.grasp_success), bool(msg.change_detected), after.color, after.height)))
    if missing:
        LOG.warning("%s: %d of %d transitions lack a heightmap with their stamps and were skipped",
                    path, missing, len(resolved))
    return BagLoad(samples, count, len(resolved), missing)


def split_holdout(samples: list[BagSample], fraction: float) -> tuple[list[BagSample], list[BagSample]]:
    """(train, held-out): the last ``fraction`` of one bag's samples are held back, so the test
    scenes come after (and never inside) the training scenes in time."""
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"--holdout must be in (0, 1), got {fraction}")
    cut = max(1, int(round(len(samples) * (1.0 - fraction))))
    return samples[:cut], samples[cut:]


def load_bags(paths: Iterable[pathlib.Path], fraction: float,
              max_transitions: int | None = None) -> tuple[list[BagSample], list[BagSample], dict]:
    """Train and held-out samples over several bags (each split by ``split_holdout``, after keeping
    only its first ``max_transitions`` samples when given) and counts per bag."""
    train, held, counts = [], [], {}
    for path in paths:
        loaded = load_bag(path)
        a, b = split_holdout(loaded.samples[:max_transitions] if max_transitions else loaded.samples, fraction)
        train += a
        held += b
        counts[str(path)] = {"heightmaps": loaded.heightmaps, "transitions": loaded.transitions,
                             "missing": loaded.missing, "train": len(a), "held_out": len(b)}
    return train, held, counts
