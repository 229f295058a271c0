"""Which pushes earn the paper's push reward.

The paper pays 0.5 for any push that changes the scene. Near the workspace edge the cheapest change
is to shove objects out of view: on our packed scenes, 7 of VPG's 8 failed runs ended with the pack
pushed out (docs/results.md, 2026-12-17). ``in_view`` pays only a push that keeps what it moved in
the workspace, judged from the heightmaps alone, as a real cell must.
"""
from __future__ import annotations

import numpy as np

from .action_selection import object_mask

PUSH_REWARDS = ("changed", "in_view")


def occupied_cells(height_hm: np.ndarray, object_height_m: float) -> int:
    """Cells of the heightmap higher than ``object_height_m`` above the table: the objects' top view."""
    return int(np.count_nonzero(object_mask(height_hm, object_height_m, 0)))


def lost_from_view(before_hm: np.ndarray, after_hm: np.ndarray, object_height_m: float,
                   tolerance: float) -> bool:
    """True when the occupied top view shrank by more than ``tolerance`` of what it was: objects
    left the workspace (a push cannot make an object smaller seen from above, short of tipping it)."""
    before = occupied_cells(before_hm, object_height_m)
    return before > 0 and occupied_cells(after_hm, object_height_m) < (1.0 - tolerance) * before


def workspace_empty(height_hm: np.ndarray, object_height_m: float) -> bool:
    """Nothing left in view: the episode is over, so the next state has no value to bootstrap."""
    return occupied_cells(height_hm, object_height_m) == 0


__all__ = ["PUSH_REWARDS", "occupied_cells", "lost_from_view", "workspace_empty"]
