"""The tool_contact_controller stand-in's contact test (no ROS): the mean |F| of the last few
control cycles against the limit, with the cycles before the goal counting as no force."""
import pytest

from vpg_sim_bridge.tool_contact_standin import ContactDetector


def test_one_spike_does_not_trip_but_a_held_contact_does():
    detector = ContactDetector(5.0, window=3)
    assert not detector.update(12.0)  # (12 + 0 + 0) / 3 = 4 N
    assert detector.update(4.0)       # (12 + 4) / 3 = 5.3 N


def test_a_restart_forgets_the_forces_before_the_goal():
    detector = ContactDetector(5.0, window=3)
    for _ in range(3):
        detector.update(4.9)
    detector.restart()
    assert not detector.update(4.9) and not detector.update(4.9) and not detector.update(4.9)
    assert detector.update(5.5)


@pytest.mark.parametrize("force_n, window", [(0.0, 3), (-1.0, 3), (5.0, 0)])
def test_a_limit_or_window_that_cannot_work_is_refused(force_n, window):
    with pytest.raises(ValueError):
        ContactDetector(force_n, window)
