"""``vpg evaluate --inprocess``: the test runs of evaluate_cli with the libraries in one process.

Testing as the paper (and the graph path): greedy actions, no learning, the weights reset to the
checkpoint before each run. The policy configuration (network, method, object mask, rotations)
is the one stored in the checkpoint, so a model is tested as it was trained.
"""
from __future__ import annotations

import logging
import pathlib
import sys
import time

from vpg_bringup.episode import RunRecord

LOG = logging.getLogger(__name__)
DEFAULT_WEIGHTS = {"vpg": "weights/vpg_default.pt", "grasping-only": "weights/grasping_only.pt",
                   "reactive": "weights/reactive.pt"}


def repo_root() -> pathlib.Path:
    from vpg_perception.cell_config import find_config_dir
    return find_config_dir().parent


def default_weights(method: str) -> pathlib.Path:
    """The shipped weights of ``method``: config/policy.yaml ``weights`` for vpg, else weights/<method>.pt
    (relative paths are taken from the repository root)."""
    from vpg_bringup.inprocess_loop import policy_defaults
    name = policy_defaults().get("weights") if method == "vpg" else ""
    path = pathlib.Path(name or DEFAULT_WEIGHTS[method])
    return path if path.is_absolute() else repo_root() / path


def checkpoint_config(weights: pathlib.Path, method: str):
    """PolicyConfig stored in ``weights`` (CPU), test-time settings it lacks from config/policy.yaml;
    ValueError when it was trained for another method."""
    from vpg_bringup.inprocess_loop import METHOD_NAMES
    from vpg_policy.checkpoint import read_checkpoint
    from vpg_policy.config import PolicyConfig
    stored = read_checkpoint(weights)["config"]
    if stored.get("method") != METHOD_NAMES[method]:
        raise ValueError(f"{weights} holds a {stored.get('method')} policy, not {METHOD_NAMES[method]}: "
                         "pass --method to match, or other --weights")
    from vpg_bringup.evaluate_cli import TESTED_SETTINGS
    from vpg_bringup.inprocess_loop import policy_defaults
    # A test-time setting the checkpoint does not store comes from config/policy.yaml, as policy_node
    # takes it from its parameter file on the graph path.
    defaults = {k: v for k, v in policy_defaults().items() if k in TESTED_SETTINGS}
    return PolicyConfig.from_mapping({**defaults, **stored, "device": "cpu"})


def evaluate_inprocess(args, scenarios, progress=sys.stderr) -> tuple[dict[str, list[RunRecord]], str]:
    """Records per scenario and the weights used; raises FileNotFoundError / ValueError / CheckpointError."""
    from vpg_bringup.inprocess_cell import InProcessCell
    from vpg_bringup.inprocess_loop import InProcessPolicy, run_episode

    weights = args.weights or default_weights(args.method)
    if not weights.is_file():
        raise FileNotFoundError(f"weights {weights} do not exist: train first or pass --weights")
    config = checkpoint_config(weights, args.method)
    policy = InProcessPolicy(config, weights=weights, reuse_forward=False)
    records: dict[str, list[RunRecord]] = {}
    total = len(scenarios) * args.runs
    started = time.monotonic()
    done = 0
    # Each run as if alone: `--runs 1 --seed S` repeats run S - seed of a longer evaluation exactly.
    with InProcessCell(restart_clock=True) as cell:
        for name, num_objects, test_case in scenarios:
            for i in range(args.runs):
                record = run_episode(cell, policy, name, num_objects, test_case, args.seed + i, explore=False,
                                     train=False, reset_weights=True, max_no_change=args.max_no_change)
                records.setdefault(name, []).append(record)
                done += 1
                eta = (time.monotonic() - started) / done * (total - done)
                print(f"[evaluate {done}/{total}, ETA {eta / 60:.1f} min] {name} seed {args.seed + i}: "
                      f"{record.grasp_successes}/{record.num_objects} objects in {record.actions} actions "
                      f"({record.grasp_attempts} grasps), {record.end_reason}", file=progress, flush=True)
    return records, str(weights)
