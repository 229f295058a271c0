"""``bench/camera.py`` smoke test with a tiny budget: a real sim_node, both windows, the in-process
render baseline and the JSON summary. Rates are the benchmark's business (docs/benchmarks.md), so
none is asserted here, and neither is the exit code (1 when the 5 Hz target is missed)."""
import json

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]
pytest.importorskip("rclpy")

from vpg_sim_bridge import bench  # noqa: E402


def test_bench_json_summary(capsys):
    code = bench.main(["--seconds", "1", "--render-frames", "2", "--objects", "0", "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert code == (0 if all(summary["targets_met"].values()) else 1)
    assert summary["render"]["n"] == 2 and summary["render"]["median_ms"] > 0
    assert summary["camera_rate_hz"] == 10.0 and summary["nominal_hz"] == 10.0
    for window in ("resting", "sweeping"):
        assert summary[window]["wall_s"] >= 1.0 and summary[window]["stamps_increasing"], summary[window]
    assert summary["bound_hz"] == pytest.approx(min(summary["nominal_hz"], summary["render"]["ceiling_hz"]), abs=0.01)
