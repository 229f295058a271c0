"""``vpg train --inprocess``: the paper's training protocol with the libraries in one process.

Same log (train_log.jsonl), plot (train_curve.png) and resume rules as the graph path in
train_cli: the checkpoint ``<out>/checkpoints/latest.pt`` holds weights, optimiser, iteration
and replay; on restart the log is cut back to the checkpoint's iteration and training goes on
with a new scene. Ctrl-C / SIGTERM / ``--minutes`` stop after the current action and save.
"""
from __future__ import annotations

import dataclasses
import json
import logging
import pathlib
import signal
import sys
import time

LOG = logging.getLogger(__name__)


def _cut_log(path: pathlib.Path, iteration: int) -> list[dict]:
    """Keep only log rows up to ``iteration`` (the checkpoint's), rewriting the file."""
    from vpg_bringup.train_cli import read_log
    rows = [r for r in read_log(path) if r["iteration"] <= iteration]
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return rows


def train_inprocess(args) -> int:
    from vpg_bringup.inprocess_cell import InProcessCell
    from vpg_bringup.inprocess_evaluate import repo_root
    from vpg_bringup.inprocess_loop import InProcessPolicy, StepLog, make_policy_config, run_episode
    from vpg_bringup.train_cli import plot_training

    args.out.mkdir(parents=True, exist_ok=True)
    log_path = args.out / "train_log.jsonl"
    latest = args.out / "checkpoints" / "latest.pt"
    overrides = {"device": "cpu", "num_threads": args.threads}
    if args.learning_rate is not None:
        overrides["learning_rate"] = args.learning_rate
    if args.object_mask is not None:
        overrides["use_object_mask"] = args.object_mask
    config = make_policy_config(args.method, args.seed, overrides)
    resume = latest.is_file()
    policy = InProcessPolicy(config, checkpoint_dir=latest.parent, resume=resume)
    iteration = policy.trainer.iteration
    rows = _cut_log(log_path, iteration) if resume else []
    if not resume and log_path.exists():
        log_path.unlink()
    episode = rows[-1]["episode"] + 1 if rows else 0
    if resume:
        print(f"vpg train: resuming from {latest} at iteration {iteration}, episode {episode}", file=sys.stderr)
    (args.out / "train_config.json").write_text(json.dumps(
        {"method": args.method, "objects": args.objects, "seed": args.seed, "iterations": args.iterations,
         "policy": config.as_dict()}, indent=2))
    if iteration >= args.iterations:
        print(f"vpg train: {latest} already holds {iteration} iterations (>= --iterations)", file=sys.stderr)
        plot_training(rows, args.out / "train_curve.png")
        return 0

    stop = {"reason": ""}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(reason="SIGTERM"))
    started = time.monotonic()
    deadline = started + args.minutes * 60.0 if args.minutes else None
    first_iteration = iteration
    wall_offset = rows[-1]["wall_s"] if rows else 0.0

    class _Stop(Exception):
        pass

    recorder = None
    if args.record:
        from vpg_bringup.inprocess_recording import InProcessRecorder
        bag = repo_root() / "bags" / f"{args.record}.mcap"
        if bag.exists():
            bag = bag.with_name(f"{args.record}_from{iteration}.mcap")
        recorder = InProcessRecorder(bag)
        print(f"vpg train: recording /vpg/heightmap and /vpg/transitions to {bag}", file=sys.stderr)

    with open(log_path, "a") as log_file, InProcessCell() as cell:
        def on_step(record, outcome, step, choice):
            nonlocal iteration
            iteration += 1
            if recorder is not None:
                recorder.write_step(step, choice)
            result = policy.last_train
            row = StepLog(iteration, episode, outcome.primitive, bool(outcome.grasp_success),
                          bool(outcome.change_detected), outcome.reward, bool(outcome.explored), outcome.q_value,
                          outcome.ok, round(wall_offset + time.monotonic() - started, 2), choice.row, choice.col,
                          choice.rotation, int(step.objects_left),
                          result.loss if result is not None else float("nan"),
                          result.label if result is not None else float("nan"))
            log_file.write(json.dumps(dataclasses.asdict(row)) + "\n")
            log_file.flush()
            rate = (iteration - first_iteration) / max(time.monotonic() - started, 1e-6)
            left = args.iterations - iteration
            eta_s = left / rate if rate > 0 else float("inf")
            if deadline is not None:
                eta_s = min(eta_s, max(deadline - time.monotonic(), 0.0))
            done = iteration / args.iterations
            bar = "#" * int(30 * done) + "-" * (30 - int(30 * done))
            print(f"\r[{bar}] {iteration}/{args.iterations} {rate * 60:4.1f} it/min ETA {eta_s / 60:5.1f} min",
                  end="", file=sys.stderr, flush=True)
            if iteration % args.checkpoint_every == 0:
                policy.save()
            if iteration >= args.iterations:
                stop["reason"] = stop["reason"] or "iterations reached"
            if deadline is not None and time.monotonic() >= deadline:
                stop["reason"] = stop["reason"] or f"--minutes {args.minutes} reached"
            if stop["reason"]:
                raise _Stop

        try:
            while not stop["reason"]:
                run_episode(cell, policy, "train", args.objects, "", args.seed + episode, explore=True, train=True,
                            reset_weights=False, on_step=on_step)
                episode += 1
        except (_Stop, KeyboardInterrupt):
            stop["reason"] = stop["reason"] or "Ctrl-C"
        finally:
            policy.save()
            if recorder is not None:
                recorder.close()
    rows = _cut_log(log_path, policy.trainer.iteration)
    plot_training(rows, args.out / "train_curve.png")
    print(f"\nvpg train: stopped ({stop['reason']}) at iteration {policy.trainer.iteration}; log {log_path}, "
          f"curve {args.out / 'train_curve.png'}, checkpoint {latest}", file=sys.stderr)
    return 0


def export_weights(checkpoint: pathlib.Path, out: pathlib.Path) -> pathlib.Path:
    """A small copy of ``checkpoint`` for shipping: weights, optimiser and iteration, no replay."""
    from vpg_policy.checkpoint import load_checkpoint, save_checkpoint, read_checkpoint
    from vpg_policy.config import PolicyConfig
    from vpg_policy.trainer import Trainer
    payload = read_checkpoint(checkpoint)
    trainer = Trainer(PolicyConfig.from_mapping({**payload["config"], "device": "cpu"}))
    load_checkpoint(trainer, checkpoint, resume=True)
    return save_checkpoint(trainer, out, include_replay=False)
