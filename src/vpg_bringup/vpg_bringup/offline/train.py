"""``vpg train --bags BAG...``: Q-learning on recorded transitions, checked on held-back ones.

Each bag's transitions are split in time (the last ``--holdout`` fraction held back). The policy
(fresh, or ``--weights``) is scored on the held-out part, trained with the same
``Trainer.train_step`` as online training (executed sample + one prioritised replay) for
``--epochs`` passes over the training part (or until ``--minutes``), then scored again.
Scores: the Huber TD loss at the executed cell against each model's own target, and how well the
Q value of the executed action ranks outcomes (ROC AUC: grasp Q vs grasp success, push Q vs scene
change; 0.5 = no better than chance). Writes offline_metrics.json, offline_log.jsonl and
checkpoints/latest.pt (weights + optimiser, no replay) under --out.
"""
from __future__ import annotations

import json
import logging
import math
import sys
import time

import numpy as np

LOG = logging.getLogger(__name__)


def roc_auc(scores: list[float], labels: list[bool]) -> float:
    """Probability that a random positive scores above a random negative (ties count half); NaN
    when one class is missing."""
    pos = [s for s, y in zip(scores, labels) if y]
    neg = [s for s, y in zip(scores, labels) if not y]
    if not pos or not neg:
        return math.nan
    order = np.argsort(np.array(pos + neg), kind="stable")
    ranks = np.empty(len(order))
    values = np.array(pos + neg)[order]
    i = 0
    while i < len(values):  # average ranks over ties
        j = i
        while j + 1 < len(values) and values[j + 1] == values[i]:
            j += 1
        ranks[order[i:j + 1]] = (i + j) / 2.0 + 1.0
        i = j + 1
    rank_sum = ranks[: len(pos)].sum()  # the positives come first in pos + neg
    return float((rank_sum - len(pos) * (len(pos) + 1) / 2.0) / (len(pos) * len(neg)))


def held_out_metrics(trainer, samples) -> dict:
    """TD Huber loss and outcome-ranking AUCs of ``trainer``'s network on ``samples`` (BagSample)."""
    import torch
    from vpg_policy.networks import heightmap_tensor
    from vpg_perception.task import Primitive

    losses, q_grasp, y_grasp, q_push, y_push = [], [], [], [], []
    trainer.network.eval()
    for sample in samples:
        t = sample.transition
        if t.primitive not in trainer.network.primitives:
            continue
        with torch.no_grad():
            maps = trainer.network(heightmap_tensor(t.color_hm, t.height_hm, trainer.device), [t.rotation])
            q = float(maps[t.primitive][0, t.row, t.col])
        label = trainer.label(t)
        error = abs(q - label)
        delta = trainer.config.huber_delta
        losses.append(0.5 * error ** 2 / delta if error < delta else error - 0.5 * delta)
        if t.primitive == Primitive.GRASP:
            q_grasp.append(q)
            y_grasp.append(bool(t.grasp_success))
        elif t.primitive == Primitive.PUSH:
            q_push.append(q)
            y_push.append(bool(t.change_detected))
    return {"samples": len(losses), "td_huber_loss": float(np.mean(losses)) if losses else math.nan,
            "grasp_auc": roc_auc(q_grasp, y_grasp), "grasps": len(q_grasp), "grasp_successes": int(sum(y_grasp)),
            "push_auc": roc_auc(q_push, y_push), "pushes": len(q_push), "push_changes": int(sum(y_push))}


def make_trainer(args):
    from vpg_bringup.policy_settings import make_policy_config
    from vpg_policy.checkpoint import load_checkpoint, read_checkpoint
    from vpg_policy.config import PolicyConfig
    from vpg_policy.trainer import Trainer
    overrides = {"device": "cpu", "num_threads": args.threads}
    if args.learning_rate is not None:
        overrides["learning_rate"] = args.learning_rate
    if getattr(args, "push_reward", None) is not None:
        overrides["push_reward"] = args.push_reward
    if args.weights:
        stored = read_checkpoint(args.weights)["config"]
        config = PolicyConfig.from_mapping({**stored, **overrides})
        trainer = Trainer(config)
        load_checkpoint(trainer, args.weights, resume=False)
    else:
        trainer = Trainer(make_policy_config(args.method, args.seed, overrides))
    return trainer


def train_offline(args) -> int:
    from vpg_bringup.offline.bags import load_bags
    from vpg_policy.checkpoint import save_checkpoint

    try:
        train, held, counts = load_bags(args.bags, args.holdout, args.max_transitions)
    except (FileNotFoundError, ValueError) as error:
        print(f"vpg train: {error}", file=sys.stderr)
        return 2
    if not train or not held:
        print(f"vpg train: the bags hold {len(train)} training and {len(held)} held-out transitions; "
              "record longer runs (vpg train --record NAME)", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)  # only now: a refused run leaves nothing behind
    trainer = make_trainer(args)
    print(f"vpg train --bags: {len(train)} training, {len(held)} held-out transitions; scoring the start model",
          file=sys.stderr)
    before = held_out_metrics(trainer, held)
    rng = np.random.default_rng(args.seed)
    started = time.monotonic()
    deadline = started + args.minutes * 60.0 if args.minutes else None
    total = args.epochs * len(train)
    steps = 0
    stopped = ""
    with open(args.out / "offline_log.jsonl", "w") as log_file:
        try:
            for epoch in range(args.epochs):
                for k in rng.permutation(len(train)):
                    result = trainer.train_step(train[int(k)].transition)
                    steps += 1
                    log_file.write(json.dumps({"step": steps, "epoch": epoch, **result.metrics()}) + "\n")
                    rate = steps / max(time.monotonic() - started, 1e-6)
                    print(f"\r[offline {steps}/{total}] {rate * 60:5.1f} steps/min ETA "
                          f"{(total - steps) / rate / 60:5.1f} min", end="", file=sys.stderr, flush=True)
                    if deadline is not None and time.monotonic() > deadline:
                        stopped = f"--minutes {args.minutes} reached"
                        raise StopIteration
        except (StopIteration, KeyboardInterrupt):
            stopped = stopped or "Ctrl-C"
    print("", file=sys.stderr)
    after = held_out_metrics(trainer, held)
    checkpoint = save_checkpoint(trainer, args.out / "checkpoints" / "latest.pt", include_replay=False)
    summary = {"bags": counts, "train_transitions": len(train), "held_out_transitions": len(held),
               "train_steps": steps, "epochs": args.epochs, "stopped": stopped or "epochs done",
               "method": trainer.config.method, "start_weights": str(args.weights) if args.weights else "fresh",
               "held_out_before": before, "held_out_after": after, "checkpoint": str(checkpoint),
               "wall_s": round(time.monotonic() - started, 1)}
    (args.out / "offline_metrics.json").write_text(json.dumps(summary, indent=2))
    print(f"held-out TD Huber loss {before['td_huber_loss']:.4f} -> {after['td_huber_loss']:.4f}; grasp AUC "
          f"{before['grasp_auc']:.3f} -> {after['grasp_auc']:.3f}; push AUC {before['push_auc']:.3f} -> "
          f"{after['push_auc']:.3f} ({steps} steps); {args.out / 'offline_metrics.json'}", file=sys.stderr)
    if getattr(args, "json", False):
        print(json.dumps(summary))
    return 0
