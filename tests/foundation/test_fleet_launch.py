"""`vpg launch --cells N`: each cell's nodes under /cell_<k> with the cell's own parameter sections,
clock and logs, one shared node for all; a cell whose node dies is taken down alone (issue 17)."""
import os
import pathlib
import re
import signal
import sys

import pytest
import yaml

from conftest import CONFIG, spin_until
from test_launcher import SERVER, Launch, descendants_of, wait_until

pytestmark = pytest.mark.ros


def fleet_graph(folder: pathlib.Path) -> pathlib.Path:
    """echo_cell runs once per cell, echo_shared once for the graph."""
    (folder / "graphs").mkdir(parents=True, exist_ok=True)
    (folder / "fastdds_shm.xml").write_text((CONFIG / "fastdds_shm.xml").read_text())
    (folder / "echo.yaml").write_text("/**:\n  ros__parameters:\n    use_sim_time: false\n"
                                      "echo_cell:\n  ros__parameters:\n    probe: 1\n")
    nodes = "".join(
        f"  - name: {name}\n    package: vpg_bringup\n    executable: {sys.executable}\n"
        f"    args: [{SERVER}]\n    params: [echo.yaml]\n    shared: {shared}\n"
        for name, shared in (("echo_cell", "false"), ("echo_shared", "true")))
    path = folder / "graphs" / "echo_fleet.yaml"
    path.write_text(f"description: a cell node and a shared one\nnodes:\n{nodes}")
    return path


def cell_pids(launch: Launch) -> dict[str, int]:
    pids = {}
    for line in launch.lines:
        match = re.match(r"\[([\w/]+)\s*\] started \(pid (\d+)\)", line)
        if match:
            pids[match.group(1)] = int(match.group(2))
    return pids


def specs_for(argv: list[str]):
    from vpg_bringup.graph.graph_file import load_graph, resolve_graph_path
    from vpg_bringup.graph.launcher import build_parser
    args = build_parser().parse_args(argv)
    return args, load_graph(resolve_graph_path(args.graph, CONFIG))


def test_the_sim_graph_with_two_cells_namespaces_all_but_the_learner(tmp_path):
    from vpg_bringup.graph.launcher import child_specs
    args, graph = specs_for(["sim", "--cells", "2", "-p", "cell_2/sim_node:seed=7", "-p", "executor_node:explore=false",
                             "--record", "fleet"])
    specs = {s.name: s for s in child_specs(graph, args, CONFIG, tmp_path)}
    assert sorted(specs) == sorted(["policy_node"] + [f"cell_{k}/{n}" for k in (1, 2)
                                                      for n in ("sim_node", "heightmap_node", "executor_node")])
    for name, spec in specs.items():
        if name == "policy_node":
            assert spec.cell == "" and "__ns:=" not in " ".join(spec.argv)
            override = yaml.safe_load(pathlib.Path(spec.argv[-1]).read_text())
            assert override["policy_node"]["ros__parameters"] == {"cells": "cell_1,cell_2", "use_sim_time": False}
            continue
        cell = name.split("/")[0]
        assert spec.cell == cell
        argv = spec.argv
        assert argv[argv.index("__ns:=/" + cell) - 1] == "-r" and "/clock:=clock" in argv
        files = [pathlib.Path(argv[i + 1]) for i, a in enumerate(argv) if a == "--params-file"]
        sections = {k for f in files for k in yaml.safe_load(f.read_text())}
        # The node's own sections are the cell's now; /** sections apply as before.
        node = name.split("/")[1]
        assert f"/{cell}/{node}" in sections and node not in sections and "/**" in sections
    override = yaml.safe_load(pathlib.Path(specs["cell_2/sim_node"].argv[-1]).read_text())
    assert override == {"/cell_2/sim_node": {"ros__parameters": {"seed": 7}}}
    assert "seed" not in pathlib.Path(specs["cell_1/sim_node"].argv[-1]).read_text()
    executors = [yaml.safe_load(pathlib.Path(specs[f"cell_{k}/executor_node"].argv[-1]).read_text())
                 for k in (1, 2)]
    assert [e[f"/cell_{k}/executor_node"]["ros__parameters"]["record_name"] for k, e in enumerate(executors, 1)] == \
        ["fleet-cell_1", "fleet-cell_2"]
    assert all(e[f"/cell_{k}/executor_node"]["ros__parameters"]["explore"] is False
               for k, e in enumerate(executors, 1))


def test_a_cell_override_needs_cells_and_a_known_node(tmp_path):
    from vpg_bringup.graph.launcher import child_specs
    args, graph = specs_for(["sim", "-p", "cell_1/sim_node:seed=1"])
    with pytest.raises(ValueError, match="needs --cells"):
        child_specs(graph, args, CONFIG, tmp_path)
    args, graph = specs_for(["sim", "--cells", "2", "-p", "cell_3/sim_node:seed=1"])
    with pytest.raises(ValueError, match="cell_3/sim_node"):
        child_specs(graph, args, CONFIG, tmp_path)
    args, graph = specs_for(["sim", "--cells", "2", "-p", "cell_1/policy_node:seed=1"])
    with pytest.raises(ValueError, match="cell_1/policy_node"):  # the learner is not a cell's
        child_specs(graph, args, CONFIG, tmp_path)


def test_a_dead_cell_is_taken_down_alone_and_the_last_one_stops_the_graph(tmp_path, rclpy_node):
    launch = Launch(fleet_graph(tmp_path), "--cells", "2")
    try:
        for name in ("cell_1/echo_cell", "cell_2/echo_cell", "echo_shared"):
            assert launch.wait_for_output(re.escape(name) + r"\s*\] interface_echo_server ready"), launch.text()
        # The nodes are where the graph says: in the cell's namespace, with its own parameter section.
        assert spin_until(rclpy_node, lambda: {("echo_cell", "/cell_1"), ("echo_cell", "/cell_2"),
                                               ("echo_shared", "/")}
                          <= set(rclpy_node.get_node_names_and_namespaces()), 20.0)
        pids = cell_pids(launch)
        os.kill(pids["cell_2/echo_cell"], signal.SIGKILL)
        assert launch.wait_for_output(r"cell cell_2 is out \(cell_2/echo_cell was killed by SIGKILL\)"), launch.text()
        assert launch.proc.poll() is None, "the other cell and the shared node must go on"
        assert all(pathlib.Path(f"/proc/{pids[n]}").exists() for n in ("cell_1/echo_cell", "echo_shared"))
        os.kill(pids["cell_1/echo_cell"], signal.SIGKILL)
        assert launch.proc.wait(timeout=30) == 1, launch.text()
        assert "node cell_1/echo_cell was killed by SIGKILL; stopped the graph" in launch.text()
        assert wait_until(lambda: not descendants_of(set(pids.values())), 20)
    finally:
        launch.kill()


def test_policy_node_refuses_a_bad_cell_list():
    from vpg_policy.policy_node import parse_cells
    assert parse_cells("") == [""]
    assert parse_cells(" cell_1, /cell_2 ") == ["cell_1", "cell_2"]
    for bad, why in (("cell_0", "k >= 1"), ("robot_a", "cell_<k>"), ("cell_1,cell_1", "more than once")):
        with pytest.raises(ValueError, match=re.escape(why)):
            parse_cells(bad)


def test_names_inside_a_cell():
    from vpg_perception.ros_names import cell_name, in_cell
    assert in_cell("/vpg/heightmap") == "vpg/heightmap"
    assert cell_name("cell_2", "/joint_states") == "/cell_2/joint_states"
    assert cell_name("", "/joint_states") == "/joint_states"
    with pytest.raises(ValueError):
        cell_name("cell", "/x")
