"""What a training log says, per scene kind and phase of training: grasp success, pushes, and the
paper's push-then-grasp success (a grasp right after a push in the same episode, and whether it held).

    .venv/bin/python -m vpg_bringup.train_log_summary runs/vpg/train_log.jsonl [--phases 500,1500]

Prints one Markdown row per scene kind ("random", "packed"): grasp success in each phase (the
iterations up to each boundary, then the rest), and for the last phase the pushes (greedy ones in
brackets), the share of pushes that changed the scene and the push-then-grasp success. Training
figures include exploration; the bracketed greedy count says how often the policy itself chose a push.
"""
from __future__ import annotations

import argparse
import dataclasses
import pathlib
from typing import Iterable, Sequence

from vpg_bringup.training import read_log
from vpg_perception.task import Primitive

PUSH, GRASP = Primitive.PUSH, Primitive.GRASP


@dataclasses.dataclass
class PhaseCounts:
    grasps: int = 0
    held: int = 0
    pushes: int = 0
    greedy_pushes: int = 0
    pushes_changed: int = 0
    grasps_after_push: int = 0
    held_after_push: int = 0


def phase_counts(rows: Sequence[dict], scenario: str, first: int, last: int | None) -> PhaseCounts:
    """Counts over iterations first..last (inclusive; last None = to the end) of ``scenario`` episodes."""
    counts = PhaseCounts()
    previous: dict | None = None
    for row in rows:
        within = row["iteration"] >= first and (last is None or row["iteration"] <= last)
        if within and row.get("scenario", "random") == scenario:
            if row["primitive"] == GRASP:
                counts.grasps += 1
                counts.held += bool(row["grasp_success"])
                if previous is not None and previous["primitive"] == PUSH and previous["episode"] == row["episode"]:
                    counts.grasps_after_push += 1
                    counts.held_after_push += bool(row["grasp_success"])
            elif row["primitive"] == PUSH:
                counts.pushes += 1
                counts.greedy_pushes += not row["explored"]
                counts.pushes_changed += bool(row["change_detected"])
        previous = row
    return counts


def percent(part: int, whole: int) -> str:
    return f"{100 * part / whole:.0f} % ({part}/{whole})" if whole else "-"


def summary_rows(rows: Sequence[dict], phases: Sequence[int]) -> list[str]:
    """Markdown rows (header first) for ``rows`` cut at the ``phases`` boundaries."""
    end = rows[-1]["iteration"] if rows else 0
    bounds = [1] + [b + 1 for b in phases] + [None]
    labels = [f"{lo}-{hi - 1}" for lo, hi in zip(bounds[:-2], bounds[1:-1])] + [f"{bounds[-2]}-{end}"]
    header = (["| scenes | actions | "] + [f"grasp success {label} | " for label in labels]
              + [f"pushes (greedy) {labels[-1]} | pushes that changed the scene | push-then-grasp {labels[-1]} |"])
    out = ["".join(header), "|---|---:|" + "---:|" * (len(labels) + 3)]
    for scenario in ("random", "packed"):
        actions = sum(1 for r in rows if r.get("scenario", "random") == scenario)
        if not actions:
            continue
        per_phase = [phase_counts(rows, scenario, lo, None if hi is None else hi - 1)
                     for lo, hi in zip(bounds[:-1], bounds[1:])]
        last = per_phase[-1]
        cells = [percent(c.held, c.grasps) for c in per_phase]
        changed = f"{100 * last.pushes_changed / last.pushes:.0f} %" if last.pushes else "-"
        out.append(f"| {scenario} | {actions} | " + " | ".join(cells)
                   + f" | {last.pushes} ({last.greedy_pushes}) | {changed} | "
                   + f"{percent(last.held_after_push, last.grasps_after_push)} |")
    return out


def main(argv: Iterable[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m vpg_bringup.train_log_summary",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("log", type=pathlib.Path, help="a run's train_log.jsonl")
    parser.add_argument("--phases", default="500,1500",
                        help="iterations that end each phase but the last, comma-separated (default 500,1500)")
    args = parser.parse_args(list(argv) if argv is not None else None)
    if not args.log.is_file():
        parser.error(f"{args.log}: no such file (a run's log is <out>/train_log.jsonl)")
    try:
        phases = sorted(int(v) for v in args.phases.split(",") if v.strip())
    except ValueError:
        parser.error(f"--phases {args.phases!r}: give iterations as integers, comma-separated")
    rows = read_log(args.log)
    if not rows:
        parser.error(f"{args.log}: no rows")
    print("\n".join(summary_rows(rows, phases)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
