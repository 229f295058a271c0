"""The force guard of a motion: watch the flange wrench and say when contact calls for a stop.

A UR's wrench estimate is noisy (a few newtons) and spiky at impacts, so the guard acts on the
mean |F| of the last ``window`` samples, not on one reading. With no limit it only watches, so
every motion still reports its largest force.
"""
from __future__ import annotations

import collections
import math
from typing import Optional, Sequence

import numpy as np

__all__ = ["ForceGuard", "FREE_FORCE_N", "is_free"]

# Below this |F| (N) the tool counts as touching nothing: where a contact stop returns the arm to.
FREE_FORCE_N = 0.5


def is_free(wrench: Sequence[float]) -> bool:
    return float(np.linalg.norm(np.asarray(wrench, dtype=float)[:3])) < FREE_FORCE_N


class ForceGuard:
    """Feed it every wrench sample of a motion (``update``); it trips once the moving average of
    |F| over ``window`` samples passes ``limit_n`` newtons (None or <= 0: never trips).
    ``tool_contact``: the motion must touch nothing, so a backend that can also has the robot
    controller stop it on contact (the UR's tool contact), which no PC load delays."""

    def __init__(self, limit_n: Optional[float], window: int = 3, tool_contact: bool = False):
        if window < 1:
            raise ValueError(f"force filter window must be >= 1 sample, got {window}")
        self.limit_n = float(limit_n) if limit_n is not None and limit_n > 0 else None
        self.tool_contact = bool(tool_contact) and self.limit_n is not None
        self._recent: collections.deque = collections.deque(maxlen=int(window))
        self.tripped = False
        self.max_force_n = 0.0
        self.samples = 0

    @property
    def filtered_n(self) -> float:
        """Mean |F| of the last ``window`` samples; a guarded motion starts free of contact, so
        samples before its first count as 0 (one spike at the start does not trip it either)."""
        return float(sum(self._recent) / self._recent.maxlen)

    def update(self, wrench: Sequence[float]) -> bool:
        """Take one (fx, fy, fz, tx, ty, tz) sample; True when the guard trips (now or before)."""
        force = float(np.linalg.norm(np.asarray(wrench, dtype=float)[:3]))
        if not math.isfinite(force):
            raise ValueError(f"wrench sample {list(wrench)} is not finite")
        self._recent.append(force)
        self.samples += 1
        self.max_force_n = max(self.max_force_n, self.filtered_n)
        if self.limit_n is not None and self.filtered_n > self.limit_n:
            self.tripped = True
        return self.tripped
