"""Random requests to a running sim graph (real processes): every node keeps answering, refuses
what it cannot do, and a normal reset + select + grasp works afterwards; no recorded trajectory
leaves the joint limits. The 1,000-request run is `python -m vpg_bringup.graph.fuzz` (docs/benchmarks.md)."""
import pytest

from vpg_bringup.graph import fuzz


def test_reasons_count_together_whatever_their_numbers():
    assert fuzz.reason_of("pixel_row 9999 outside 0..223") == fuzz.reason_of("pixel_row -5 outside 0..223")


@pytest.mark.slow
@pytest.mark.ros
def test_random_requests_leave_every_node_answering(tmp_path):
    from vpg_bringup.graph.client import GraphClient
    from vpg_bringup.graph.process import launched_graph
    with open(tmp_path / "graph.log", "w") as log:
        params = ["executor_node:record=true", "executor_node:record_name=fuzz", f"executor_node:record_dir={tmp_path}"]
        with launched_graph("sim", params=params, log_stream=log):
            client = GraphClient()
            try:
                client.wait_for_graph(timeout_s=180)
                report = fuzz.fuzz(client, requests=40, seed=3, progress=None)
                after = fuzz.normal_step(client)
            finally:
                client.close()
    for name, tally in report.items():
        assert tally["unanswered"] == 0, (name, tally)
        assert tally["answered"] == 40
    assert sum(t["refused"] for t in report.values()) > 0  # the fuzz did send bad requests
    assert after["objects"] == 4 and after["ok"], after
    limits = fuzz.trajectories_within_limits(tmp_path / "fuzz.mcap")
    assert limits["trajectories"] > 0 and limits["within_limits"], limits
