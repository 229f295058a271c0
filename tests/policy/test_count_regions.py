"""count_regions against a plain breadth-first search over the same neighbour rule, on random
patches the size of a jaw sweep (and edge shapes: one row, one column, all set, none set)."""
import collections
import math

import numpy as np
import pytest

from vpg_policy.grasp_check import count_regions


def regions_by_search(cells, heights=None, max_step_m=math.inf):
    seen = np.zeros_like(cells, dtype=bool)
    regions = 0
    for start in zip(*np.nonzero(cells)):
        if seen[start]:
            continue
        regions += 1
        seen[start] = True
        queue = collections.deque([start])
        while queue:
            r, c = queue.popleft()
            for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                if not (0 <= nr < cells.shape[0] and 0 <= nc < cells.shape[1]) or not cells[nr, nc] or seen[nr, nc]:
                    continue
                if heights is not None and not abs(heights[nr, nc] - heights[r, c]) < max_step_m:
                    continue
                seen[nr, nc] = True
                queue.append((nr, nc))
    return regions


@pytest.mark.parametrize("shape", [(43, 3), (43, 7), (1, 20), (20, 1), (9, 9)])
def test_count_regions_matches_a_breadth_first_search(shape):
    rng = np.random.default_rng(sum(shape))
    for _ in range(200):
        cells = rng.random(shape) < rng.uniform(0.2, 0.9)
        heights = rng.choice([0.0, 0.02, 0.05, 0.051], size=shape)
        assert count_regions(cells) == regions_by_search(cells)
        assert count_regions(cells, heights, 0.015) == regions_by_search(cells, heights, 0.015)


def test_count_regions_of_nothing_everything_and_a_step():
    assert count_regions(np.zeros((5, 4), bool)) == 0
    assert count_regions(np.ones((5, 4), bool)) == 1
    heights = np.zeros((5, 4))
    heights[3:] = 0.05   # two blocks touching along a row boundary, 5 cm apart in height
    assert count_regions(np.ones((5, 4), bool), heights, 0.015) == 2
    assert count_regions(np.ones((5, 4), bool), heights) == 1
