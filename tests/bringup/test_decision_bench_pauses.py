"""`vpg bench decision --arrivals`: when each caller calls (no ROS)."""
import statistics

import pytest

from vpg_bringup.decision_bench import main, make_pauses


def test_lockstep_callers_pause_the_same_gap_every_time():
    pauses = make_pauses("lockstep", 0.5, seed=3)
    assert [pauses() for _ in range(5)] == [0.5] * 5


def test_independent_pauses_are_seeded_exponential_draws_of_the_mean_gap():
    first, again, other = (make_pauses("independent", 0.5, seed) for seed in (0, 0, 1))
    draws = [first() for _ in range(4000)]
    assert draws[:20] == [again() for _ in range(20)]
    assert draws[:20] != [other() for _ in range(20)]
    assert statistics.mean(draws) == pytest.approx(0.5, rel=0.05)
    # Exponential: the median is ln 2 of the mean, and some pauses are far shorter than the gap.
    assert statistics.median(draws) == pytest.approx(0.5 * 0.693, rel=0.07)
    assert min(draws) < 0.05


def test_arrivals_that_cannot_work_are_refused():
    with pytest.raises(ValueError, match="mean gap > 0"):
        make_pauses("independent", 0.0, seed=0)
    with pytest.raises(ValueError, match="arrivals must be one of"):
        make_pauses("bursty", 0.5, seed=0)
    with pytest.raises(SystemExit):
        main(["--arrivals", "independent", "--gap-s", "0", "--cells", "2"])
