"""Trajectory sample times: the UR driver's controller rejects a goal whose points are not strictly
increasing in time, and a duration a hair over a multiple of the 8 ms period once gave two points
with the same nanosecond stamp (a 2-cell training run: "Time between points 99 and 100 is not
strictly increasing, it is 0.800000 and 0.800000")."""
import numpy as np

from vpg_executor.trajectory import sample_times

PERIOD = 0.008


def test_stamps_strictly_increase_and_end_at_the_duration():
    rng = np.random.default_rng(0)
    near_multiples = [k * PERIOD + eps for k in range(1, 400) for eps in (0.0, 1e-12, 1e-10, 4e-9, -1e-10)]
    for duration in near_multiples + list(rng.uniform(1e-4, 5.0, 2000)):
        times = sample_times(duration, PERIOD)
        stamps = np.round(times * 1e9).astype(np.int64)  # as Duration(sec, nanosec) carries them
        assert times[0] == 0.0 and times[-1] == duration
        assert np.all(np.diff(stamps) > 0), (duration, times[-3:])
        assert np.all(np.diff(times) <= PERIOD * 1.001)  # the last gap may take the sliver left out


def test_a_motion_of_no_duration_is_its_start_twice():
    assert sample_times(0.0, PERIOD).tolist() == [0.0, 0.0]
