"""`vpg train --inprocess --cells 2` (issue 17): two simulated cells in worker processes feed one
learner in the trainer's process. A worker killed mid-run is reported and the other cell finishes
the run; the learner's replay holds both cells' samples; a second call resumes from the checkpoint."""
import json
import os
import re
import signal
import subprocess
import sys

import pytest

from conftest import wait_until

pytestmark = pytest.mark.slow

torch = pytest.importorskip("torch")


def rows(log):
    return [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []


def train(out, iterations, stderr):
    return subprocess.Popen([sys.executable, "-m", "vpg_bringup.cli", "train", "--inprocess", "--cells", "2",
                             "--iterations", str(iterations), "--objects", "2", "--checkpoint-every", "2",
                             "--out", str(out)], stdout=subprocess.DEVNULL, stderr=stderr, text=True)


def test_two_worker_cells_feed_one_learner_and_a_killed_one_leaves_the_other_going(tmp_path):
    out, output = tmp_path / "fleet", tmp_path / "stderr.txt"
    log = out / "train_log.jsonl"
    with open(output, "w") as stderr:
        run = train(out, 8, stderr)
        try:
            pids = wait_until(lambda: (lambda found: found if len(found) == 2 else None)(
                dict(re.findall(r"(cell_\d) runs in worker process (\d+)", output.read_text()))),
                120, "both workers started", output)
            wait_until(lambda: [r for r in rows(log) if r["cell"] == "cell_2"], 300, "cell_2 acts", output)
            os.kill(int(pids["cell_2"]), signal.SIGKILL)
            assert run.wait(timeout=600) == 0, output.read_text()[-3000:]
        finally:
            if run.poll() is None:
                run.kill()
    text = output.read_text()
    assert re.search(r"cell_2 stopped after \d+ actions: cell_2: its worker process \d+ (exited|went away)", text), text
    logged = rows(log)
    assert [r["iteration"] for r in logged] == list(range(1, 9))
    assert {r["cell"] for r in logged} == {"cell_1", "cell_2"}
    # The other cell finished the run after the kill, learning as it went.
    assert logged[-1]["cell"] == "cell_1" and all(r["td_loss"] == r["td_loss"] for r in logged)
    checkpoint = torch.load(out / "checkpoints" / "latest.pt", weights_only=True)
    assert checkpoint["iteration"] == 8
    cells = list(checkpoint["replay"]["cells"])
    assert cells.count("cell_2") == sum(r["cell"] == "cell_2" for r in logged) >= 1
    assert cells.count("cell_1") == sum(r["cell"] == "cell_1" for r in logged)

    with open(output, "w") as stderr:
        assert train(out, 10, stderr).wait(timeout=600) == 0, output.read_text()[-3000:]
    assert "resuming from" in output.read_text() and "at iteration 8" in output.read_text()
    # Both cells again (a fresh worker for each); the action the other cell had in hand at the
    # 10th is learnt and logged too.
    resumed = rows(log)
    assert [r["iteration"] for r in resumed] == list(range(1, len(resumed) + 1)) and len(resumed) in (10, 11)
    assert torch.load(out / "checkpoints" / "latest.pt", weights_only=True)["iteration"] == len(resumed)
