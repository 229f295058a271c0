"""``vpg bench perception`` smoke test with a tiny budget (timings are not asserted here)."""
import json

from vpg_bringup.cli import main as vpg_main
from vpg_perception import bench


def test_bench_json_summary(capsys):
    assert bench.main(["--frames", "1", "--repeats", "2", "--reference-repeats", "1", "--boxes", "3",
                       "--all-cores", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["identical_results"] is True
    assert summary["image"] == "640x480" and summary["grid"] == "224x224"
    assert summary["library_runs"] == 2 and summary["reference_runs"] == 1
    assert summary["library_median_ms"] > 0 and summary["speedup"] > 0
    assert summary["library_path"] == "compiled kernel" and summary["numpy_version_median_ms"] > 0


def test_vpg_dispatches_bench_perception(capsys):
    assert vpg_main(["bench", "perception", "--frames", "1", "--repeats", "1", "--reference-repeats", "1",
                     "--boxes", "0", "--all-cores"]) == 0
    assert "compute_heightmap" in capsys.readouterr().out
