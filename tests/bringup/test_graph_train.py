"""``vpg train`` through the node graph (real processes): the shared training loop writes the one
log schema, policy_node learns and checkpoints, and a second call resumes from the log."""
import json
import math

import pytest


def rows_of(out):
    return [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]


@pytest.mark.slow
@pytest.mark.ros
def test_graph_training_logs_resumes_and_checkpoints(tmp_path):
    from vpg_bringup.train_cli import main
    from vpg_bringup.training import TrainLogRow
    out = tmp_path / "train"
    assert main(["--iterations", "2", "--objects", "1", "--out", str(out), "--graph-log", str(tmp_path / "g.log")]) == 0
    rows = rows_of(out)
    assert [r["iteration"] for r in rows] == [1, 2]
    assert set(rows[0]) == {f.name for f in __import__("dataclasses").fields(TrainLogRow)}
    assert all(math.isnan(r["td_loss"]) for r in rows)  # the learner's figures stay in policy_node
    assert (out / "train_curve.png").is_file()
    assert (out / "checkpoints" / "latest.pt").is_file()  # policy_node saves at shutdown
    assert main(["--iterations", "3", "--objects", "1", "--out", str(out)]) == 0
    rows = rows_of(out)
    assert [r["iteration"] for r in rows] == [1, 2, 3]
    assert rows[2]["episode"] > rows[1]["episode"]
    # Nothing left to do: no graph is started for it.
    assert main(["--iterations", "3", "--out", str(out)]) == 0
