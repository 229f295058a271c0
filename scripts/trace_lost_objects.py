#!/usr/bin/env python3
"""One greedy test run in-process, printing per action which objects left the workspace and how.

Why it exists: a run is complete only when its successful grasps reach N, so every object that
leaves without a grasp of its own (two lifted by one grasp, one knocked off) makes the run
incomplete. The simulator's ground truth (never a policy input) shows which objects left, where
they were, and which of them were lifted with the gripper when the carry to the bin began.

    .venv/bin/python scripts/trace_lost_objects.py --random 30 --seed 0
    .venv/bin/python scripts/trace_lost_objects.py --test-case test-10-obj-03.txt   # a shipped case by name, or a path
    .venv/bin/python scripts/trace_lost_objects.py --random 30 --seed 0 --open-width 0.1 --grasp-depth 0.04 \\
        --top-layer 0 --no-single-object     # the settings the policy was trained with

The executor and policy settings default to config/sim_cell.yaml and the checkpoint (test-time
settings it lacks from config/policy.yaml), as `vpg evaluate --inprocess` uses them.
"""
from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys

import numpy as np


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    scene = parser.add_mutually_exclusive_group()
    scene.add_argument("--random", type=int, default=30, help="random objects (default 30)")
    scene.add_argument("--test-case", type=pathlib.Path,
                       help="a test-case file, or the name of a shipped one (test-10-obj-03.txt), instead")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--method", default="vpg", choices=["vpg", "grasping-only", "reactive"])
    parser.add_argument("--weights", type=pathlib.Path, help="checkpoint (default: the shipped one of --method)")
    parser.add_argument("--open-width", type=float, help="executor gripper_open_width_m")
    parser.add_argument("--grasp-depth", type=float, help="executor grasp_depth_m")
    parser.add_argument("--top-layer", type=float, help="policy grasp_top_layer_m (0 = off)")
    parser.add_argument("--no-single-object", action="store_true", help="policy single_object_grasps off")
    parser.add_argument("--max-actions", type=int, default=80)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(list(sys.argv[1:] if argv is None else argv))
    from vpg_bringup.inprocess.cell import InProcessCell
    from vpg_bringup.inprocess.policy import InProcessPolicy
    from vpg_bringup.policy_settings import checkpoint_config, default_weights
    from vpg_executor import motion
    from vpg_perception.task import Primitive

    weights = args.weights or default_weights(args.method)
    config = checkpoint_config(weights, args.method)
    if args.top_layer is not None:
        config = dataclasses.replace(config, grasp_top_layer_m=args.top_layer)
    if args.no_single_object:
        config = dataclasses.replace(config, single_object_grasps=False)
    policy = InProcessPolicy(config, weights=weights, reuse_forward=False)
    with InProcessCell(restart_clock=True) as cell:
        changes = {k: v for k, v in (("gripper_open_width_m", args.open_width), ("grasp_depth_m", args.grasp_depth))
                   if v is not None}
        if changes:
            cell.executor = dataclasses.replace(cell.executor, **changes)
            cell.backend.config = cell.executor
        # Which objects are up in the air when the carry to the bin starts: those are the ones held.
        lifted: list[str] = []
        phase = motion.Arm.phase

        def watching_phase(arm, name):
            if name == "drop":
                lifted[:] = [s.name for s in cell.sim.object_states() if s.in_workspace and s.position[2] > 0.12]
            return phase(arm, name)

        motion.Arm.phase = watching_phase
        n = cell.reset(0 if args.test_case else args.random, str(args.test_case or ""), args.seed)
        before = {s.name: s for s in cell.sim.object_states()}
        print(f"N = {n} objects in the workspace ({len(before) - n} outside after the drop)")
        successes = lost = 0
        for action in range(1, args.max_actions + 1):
            lifted.clear()
            choice = policy.choose(cell.observe(), explore=False)
            step = cell.step(choice)
            after = {s.name: s for s in cell.sim.object_states()}
            gone = [k for k in after if before[k].in_workspace and not after[k].in_workspace]
            successes += int(step.grasp_success)
            kind = Primitive(choice.primitive).label
            extra = len(gone) - int(step.grasp_success)
            lost += max(extra, 0)
            note = ""
            if extra > 0:
                note = f"  <- {extra} left without a grasp of its own (lifted together: {lifted or 'none'})"
            print(f"{action:3d} {kind} cell ({choice.row}, {choice.col}) rotation {choice.rotation}: "
                  f"{'held' if step.grasp_success else 'no hold' if kind == 'grasp' else 'pushed'}, "
                  f"{step.objects_left} left; gone: "
                  + (", ".join(f"{k} ({before[k].mesh} at {np.round(before[k].position, 3).tolist()})" for k in gone)
                     or "-") + note, flush=True)
            before = after
            if step.objects_left == 0:
                break
        print(f"{successes} successful grasps for N = {n}: {'complete' if successes >= n else 'incomplete'}; "
              f"{lost} object(s) left without a grasp of their own")
    return 0


if __name__ == "__main__":
    sys.exit(main())
