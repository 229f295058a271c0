"""Pairs colour and depth frames by stamp (the small job message_filters' ApproximateTime does;
message_filters is not on PyPI). Pure Python: stamps are integer nanoseconds, payloads opaque."""
from __future__ import annotations

import collections
import dataclasses
from typing import Any, Deque


@dataclasses.dataclass(frozen=True)
class FramePair:
    """A colour frame and the depth frame matched to it; ``stamp_ns`` is the colour stamp."""

    stamp_ns: int
    color: Any
    depth: Any
    depth_stamp_ns: int


class StampPairer:
    """Matches each frame with the closest-stamped frame of the other stream within
    ``tolerance_ns`` (0 = exact stamps only). Frames arrive in stamp order per stream; once a pair
    is made, everything at or before it is dropped, so a frame is used at most once and a
    late frame never pairs backwards. Each stream keeps at most ``capacity`` unmatched frames.
    """

    def __init__(self, tolerance_ns: int = 0, capacity: int = 8):
        if tolerance_ns < 0:
            raise ValueError(f"pairing tolerance must be >= 0 ns, got {tolerance_ns}")
        if capacity < 1:
            raise ValueError(f"pairing capacity must be >= 1 frame, got {capacity}")
        self.tolerance_ns = int(tolerance_ns)
        self._colors: Deque[tuple[int, Any]] = collections.deque(maxlen=capacity)
        self._depths: Deque[tuple[int, Any]] = collections.deque(maxlen=capacity)

    def __len__(self) -> int:
        return len(self._colors) + len(self._depths)

    def add_color(self, stamp_ns: int, color: Any) -> FramePair | None:
        """Queue a colour frame; the pair it completes, if any."""
        match = self._take_closest(self._depths, stamp_ns)
        if match is None:
            self._push(self._colors, stamp_ns, color)
            return None
        self._drop_up_to(self._colors, stamp_ns)
        return FramePair(stamp_ns, color, match[1], match[0])

    def add_depth(self, stamp_ns: int, depth: Any) -> FramePair | None:
        """Queue a depth frame; the pair it completes, if any."""
        match = self._take_closest(self._colors, stamp_ns)
        if match is None:
            self._push(self._depths, stamp_ns, depth)
            return None
        self._drop_up_to(self._depths, stamp_ns)
        return FramePair(match[0], match[1], depth, stamp_ns)

    def clear(self) -> None:
        self._colors.clear()
        self._depths.clear()

    @staticmethod
    def _push(queue: Deque[tuple[int, Any]], stamp_ns: int, item: Any) -> None:
        # A repeated stamp replaces the earlier frame; a stamp going backwards (bag loop, sim reset)
        # means a new time line, so the stale frames go.
        while queue and queue[-1][0] >= stamp_ns:
            queue.pop()
        queue.append((stamp_ns, item))

    def _take_closest(self, queue: Deque[tuple[int, Any]], stamp_ns: int) -> tuple[int, Any] | None:
        best = None
        for position, (other_ns, _) in enumerate(queue):
            gap = abs(other_ns - stamp_ns)
            if gap <= self.tolerance_ns and (best is None or gap < best[0]):
                best = (gap, position)
        if best is None:
            return None
        match = queue[best[1]]
        for _ in range(best[1] + 1):
            queue.popleft()
        return match

    @staticmethod
    def _drop_up_to(queue: Deque[tuple[int, Any]], stamp_ns: int) -> None:
        while queue and queue[0][0] <= stamp_ns:
            queue.popleft()
