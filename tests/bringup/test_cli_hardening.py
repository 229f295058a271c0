"""The ``vpg`` commands as a user runs them (real processes): a graph started by a command never
outlives it, whatever stops it, and bad arguments exit 2 before anything starts."""
import os
import pathlib
import signal
import subprocess
import sys
import time
import uuid

import pytest

from conftest import node_env

VPG = pathlib.Path(sys.executable).parent / "vpg"


def marked_processes(marker: str) -> list[int]:
    """Live processes whose environment carries ``marker`` (the command and everything it started)."""
    pids = []
    for entry in pathlib.Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if f"VPG_TEST_MARKER={marker}".encode() in (entry / "environ").read_bytes().split(b"\0"):
                pids.append(int(entry.name))
        except OSError:  # gone meanwhile, or not ours
            continue
    return pids


def wait_until(condition, timeout_s: float, poll_s: float = 0.2) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(poll_s)
    return condition()


@pytest.fixture
def evaluate_with_graph(tmp_path):
    """Starts ``vpg evaluate`` through the graph (long enough not to end by itself); yields
    (process, marker) once the launcher and its four nodes run; kills whatever is left at the end."""
    marker = uuid.uuid4().hex
    env = node_env(VPG_TEST_MARKER=marker)
    proc = subprocess.Popen([str(VPG), "evaluate", "--random", "3", "--runs", "50", "--out", str(tmp_path / "ev")],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        # The command, the launcher and the four nodes.
        assert wait_until(lambda: len(marked_processes(marker)) >= 6 or proc.poll() is not None, 180.0)
        assert proc.poll() is None, proc.stderr.read()
        yield proc, marker
    finally:
        for pid in marked_processes(marker):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait(timeout=30)


@pytest.mark.slow
@pytest.mark.ros
def test_sigterm_to_evaluate_stops_the_graph_it_started(evaluate_with_graph):
    proc, marker = evaluate_with_graph
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 130
    assert wait_until(lambda: not marked_processes(marker), 60.0), f"left behind: {marked_processes(marker)}"


@pytest.mark.slow
@pytest.mark.ros
def test_kill_9_of_evaluate_leaves_no_process_behind(evaluate_with_graph):
    proc, marker = evaluate_with_graph
    proc.kill()
    proc.wait(timeout=30)
    assert wait_until(lambda: not marked_processes(marker), 60.0), f"left behind: {marked_processes(marker)}"


def run_vpg(*argv, cwd=None):
    return subprocess.run([str(VPG), *map(str, argv)], env=node_env(), capture_output=True, text=True,
                          timeout=120, cwd=cwd)


@pytest.mark.parametrize("argv, option", [
    (["evaluate", "--runs", "-1"], "--runs"),
    (["evaluate", "--random", "0"], "--random"),
    (["evaluate", "--runs", "many"], "--runs"),
    (["train", "--iterations", "0"], "--iterations"),
    (["train", "--minutes", "nan"], "--minutes"),
    (["demo", "--cases", "-2"], "--cases"),
])
def test_bad_arguments_exit_2_naming_the_option(argv, option, tmp_path):
    result = run_vpg(*argv, "--out", tmp_path / "out", cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert option in result.stderr
    assert not (tmp_path / "out").exists()


def test_train_on_an_empty_bag_folder_says_so_and_leaves_nothing(tmp_path):
    (tmp_path / "bags").mkdir()
    result = run_vpg("train", "--bags", tmp_path / "bags", "--out", tmp_path / "out")
    assert result.returncode == 2
    assert "no .mcap bags" in result.stderr
    assert not (tmp_path / "out").exists()
