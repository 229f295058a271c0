"""Prioritised experience replay by surprise (the paper's), stored compactly.

Heightmaps are kept once each (uint8 colour + float16 height: 250 KB per 224x224 frame), shared
between a transition's "after" and the next one's "before" when they are the same frame.

Sampling (the original's rule, without its off-by-one): after a step on primitive p with
reward r, the candidates are earlier samples of p with a different reward (a failed grasp
replays a success, and so on), else any earlier sample of p; they are ranked by surprise
``|Q(s, a) - target|`` ascending and the rank is drawn as ``round(u * (n - 1))`` with u from a
power law of exponent 2 (density 2u), which favours the most surprising. The chosen index is the
one returned and replayed (the original replayed the sample one before it).
"""
from __future__ import annotations

import dataclasses
import logging
from typing import Optional

import numpy as np

from .records import Transition

LOG = logging.getLogger(__name__)


@dataclasses.dataclass
class ReplayEntry:
    """A stored transition: frame ids instead of arrays, plus its latest target and surprise."""

    frame: int
    next_frame: int
    primitive: int
    row: int
    col: int
    rotation: int
    reward: float
    grasp_success: bool
    change_detected: bool
    label: float = 0.0
    surprise: float = 0.0
    cell: str = ""  # the cell it came from ("" in a graph of one cell)
    weights_version: int = -1  # the training iteration whose weights chose it; -1 unknown


class ReplayBuffer:
    def __init__(self, capacity: int = 4000):
        if capacity < 1:
            raise ValueError(f"replay capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self.entries: list[ReplayEntry] = []
        self.colors: dict[int, np.ndarray] = {}
        self.heights: dict[int, np.ndarray] = {}
        self._refs: dict[int, int] = {}
        self._next_id = 0

    def __len__(self) -> int:
        return len(self.entries)

    def _store_frame(self, color_hm: np.ndarray, height_hm: np.ndarray) -> int:
        height16 = np.asarray(np.nan_to_num(height_hm), dtype=np.float16)
        if self.entries:
            last = self.entries[-1].next_frame
            if np.array_equal(self.colors[last], color_hm) and np.array_equal(self.heights[last], height16):
                self._refs[last] += 1
                return last
        frame = self._next_id
        self._next_id += 1
        self.colors[frame] = np.ascontiguousarray(color_hm, dtype=np.uint8)
        self.heights[frame] = height16
        self._refs[frame] = 1
        return frame

    def _release(self, frame: int) -> None:
        self._refs[frame] -= 1
        if self._refs[frame] == 0:
            del self._refs[frame], self.colors[frame], self.heights[frame]

    def add(self, transition: Transition, label: float, surprise: float) -> int:
        """Store ``transition`` with its target and surprise; returns its index."""
        frame = self._store_frame(transition.color_hm, transition.height_hm)
        # The "after" frame must not be merged with the "before" one of the same transition.
        next_frame = self._next_id
        self._next_id += 1
        self.colors[next_frame] = np.ascontiguousarray(transition.next_color_hm, dtype=np.uint8)
        self.heights[next_frame] = np.asarray(np.nan_to_num(transition.next_height_hm), dtype=np.float16)
        self._refs[next_frame] = 1
        self.entries.append(ReplayEntry(frame, next_frame, int(transition.primitive), int(transition.row),
                                        int(transition.col), int(transition.rotation), float(transition.reward),
                                        bool(transition.grasp_success), bool(transition.change_detected),
                                        float(label), float(surprise), str(transition.cell),
                                        int(transition.weights_version)))
        while len(self.entries) > self.capacity:
            old = self.entries.pop(0)
            self._release(old.frame)
            self._release(old.next_frame)
        return len(self.entries) - 1

    def transition(self, index: int) -> Transition:
        """The stored transition ``index`` with float32 heights."""
        e = self.entries[index]
        return Transition(self.colors[e.frame], self.heights[e.frame].astype(np.float32), e.primitive, e.row,
                          e.col, e.rotation, e.reward, e.grasp_success, e.change_detected,
                          self.colors[e.next_frame], self.heights[e.next_frame].astype(np.float32), e.cell,
                          e.weights_version)

    def cell_counts(self) -> dict[str, int]:
        """{cell: samples of it in the buffer}."""
        counts: dict[str, int] = {}
        for e in self.entries:
            counts[e.cell] = counts.get(e.cell, 0) + 1
        return counts

    def update(self, index: int, label: float, surprise: float) -> None:
        self.entries[index].label = float(label)
        self.entries[index].surprise = float(surprise)

    def sample(self, primitive: int, reward: float, rng: np.random.Generator, power: float = 2.0,
               exclude_last: bool = True) -> Optional[int]:
        """Index of the sample to replay after a step on ``primitive`` that earned ``reward``
        (see the module docstring), or None when there is no earlier sample of that primitive."""
        limit = len(self.entries) - (1 if exclude_last else 0)
        same = [k for k in range(limit) if self.entries[k].primitive == primitive]
        candidates = [k for k in same if abs(self.entries[k].reward - reward) > 1e-6] or same
        if not candidates:
            return None
        surprise = np.array([self.entries[k].surprise for k in candidates])
        ranked = [candidates[k] for k in np.argsort(surprise, kind="stable")]
        rank = int(np.round(rng.power(power) * (len(ranked) - 1)))
        return ranked[rank]

    def nbytes(self) -> int:
        return sum(a.nbytes for a in self.colors.values()) + sum(a.nbytes for a in self.heights.values())
