"""Both paths on one seeded scene: the node graph (sim_node, heightmap_node, policy_node,
executor_node) and the in-process wiring of the same libraries, greedy with the same weights.

Returns the transitions of each side so a test (and ``python -m vpg_bringup.inprocess.compare``)
can check they agree: same primitive and rotation, the action cell within ``cell_tolerance_px``
(the graph renders its heightmap a few simulated milliseconds later than the in-process path,
so sub-millimetre settling may move an argmax by a cell), the same grasp success, change and reward.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys


@dataclasses.dataclass(frozen=True)
class PathStep:
    primitive: int
    row: int
    col: int
    rotation: int
    grasp_success: bool
    change_detected: bool
    reward: float


def _recorder(out: list[PathStep]):
    def on_step(record, step, decision) -> None:
        out.append(PathStep(int(decision.primitive), int(decision.row), int(decision.col), int(decision.rotation),
                            bool(step.grasp_success), bool(step.change_detected), float(step.reward)))
    return on_step


def inprocess_steps(weights: pathlib.Path, method: str, num_objects: int, seed: int, steps: int) -> list[PathStep]:
    from vpg_bringup.episode import run_episode
    from vpg_bringup.inprocess.cell import InProcessCell
    from vpg_bringup.inprocess.policy import InProcessPolicy
    from vpg_bringup.policy_settings import checkpoint_config
    policy = InProcessPolicy(checkpoint_config(weights, method), weights=weights, reuse_forward=False)
    out: list[PathStep] = []
    with InProcessCell() as cell:
        run_episode(cell, policy, "compare", num_objects, "", seed, explore=False, train=False, reset_weights=True,
                    max_actions=steps, on_step=_recorder(out))
    return out


def graph_steps(weights: pathlib.Path, method: str, num_objects: int, seed: int, steps: int,
                log_stream=None) -> list[PathStep]:
    from vpg_bringup.episode import run_episode
    from vpg_bringup.graph.backend import GraphAgent, GraphCell
    from vpg_bringup.graph.client import GraphClient
    from vpg_bringup.graph.process import launched_graph
    from vpg_bringup.policy_settings import checkpoint_config
    config = checkpoint_config(weights, method)
    params = [f"policy_node:weights={weights.resolve()}", f"policy_node:method={config.method}",
              "policy_node:training=false", f"policy_node:use_object_mask={str(config.use_object_mask).lower()}",
              f"policy_node:seed={config.seed}"]
    out: list[PathStep] = []
    with launched_graph("sim", params=params, log_stream=log_stream):
        client = GraphClient()
        try:
            client.wait_for_graph(timeout_s=180)
            run_episode(GraphCell(client), GraphAgent(client), "compare", num_objects, "", seed, explore=False,
                        train=False, reset_weights=True, max_actions=steps, on_step=_recorder(out))
        finally:
            client.close()
    return out


def agree(a: PathStep, b: PathStep, cell_tolerance_px: int = 2) -> bool:
    return (a.primitive == b.primitive and a.rotation == b.rotation and abs(a.row - b.row) <= cell_tolerance_px
            and abs(a.col - b.col) <= cell_tolerance_px and a.grasp_success == b.grasp_success
            and a.change_detected == b.change_detected and a.reward == b.reward)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m vpg_bringup.inprocess.compare", description=__doc__)
    parser.add_argument("--weights", type=pathlib.Path, required=True)
    parser.add_argument("--method", default="vpg")
    parser.add_argument("--objects", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=3)
    args = parser.parse_args(argv)
    ours = inprocess_steps(args.weights, args.method, args.objects, args.seed, args.steps)
    theirs = graph_steps(args.weights, args.method, args.objects, args.seed, args.steps)
    print(json.dumps({"inprocess": [dataclasses.asdict(s) for s in ours],
                      "graph": [dataclasses.asdict(s) for s in theirs],
                      "agree": [agree(a, b) for a, b in zip(ours, theirs)]}, indent=1))
    return 0 if len(ours) == len(theirs) and all(agree(a, b) for a, b in zip(ours, theirs)) else 1


if __name__ == "__main__":
    sys.exit(main())
