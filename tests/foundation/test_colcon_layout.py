"""On a robot PC the packages are built with colcon: check the layout `ros2 run` resolves
(lib/<package>/<executable> and the ament index) from a real colcon build of our Python packages."""
import os
import pathlib
import subprocess
import sys

import pytest

from conftest import REPO, VENV_BIN

EXECUTABLES = {"vpg_sim_bridge": "sim_node", "vpg_perception": "heightmap_node", "vpg_policy": "policy_node",
               "vpg_executor": "executor_node", "vpg_bringup": "vpg"}


@pytest.mark.slow
def test_colcon_build_lays_out_ros2_run_entries(tmp_path):
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix, PATH=f"{VENV_BIN}:{os.environ['PATH']}")
    out = subprocess.run(
        [str(VENV_BIN / "colcon"), "--log-base", str(tmp_path / "log"), "build", "--base-paths", str(REPO / "src"),
         "--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install"),
         "--packages-ignore", "vpg_interfaces"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    install = tmp_path / "install"
    for package, executable in EXECUTABLES.items():
        prefix = install / package
        script = prefix / "lib" / package / executable
        assert script.is_file() and os.access(script, os.X_OK), f"{script} missing"
        assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / package).is_file()
        assert (prefix / "share" / package / "package.xml").is_file()
    assert (install / "vpg_bringup" / "share" / "vpg_bringup" / "launch" / "vpg_graph.launch.py").is_file()
    # colcon compiles the heightmap kernel too (setup.py's ext_modules).
    assert list((install / "vpg_perception" / "lib").glob("python3.*/site-packages/vpg_perception/_heightmap_kernel*.so"))
    site = next((install / "vpg_bringup" / "lib").glob("python3.*/site-packages"))
    run = subprocess.run([sys.executable, str(install / "vpg_bringup" / "lib" / "vpg_bringup" / "vpg"), "--help"],
                         env=dict(env, PYTHONPATH=str(site)), capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and "vpg launch" not in run.stderr and "launch" in run.stdout
