"""``vpg train``: self-supervised training in the simulated cell through the node graph.

Runs the paper's protocol: scenes of 10 random objects, epsilon-greedy actions from policy_node in
training mode (it learns online from /vpg/transitions and saves checkpoints), a new scene when the
table is clear or after more than 10 actions without change. Writes a JSON-lines log
(train_log.jsonl), a plot like the paper's Fig. 4 (train_curve.png) and resumes after Ctrl-C from
the log and the policy's latest checkpoint.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import signal
import sys
import time

METHODS = ("vpg", "grasping-only", "reactive")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vpg train", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--method", choices=METHODS, default="vpg")
    parser.add_argument("--iterations", type=int, default=2500, help="actions to train for (paper: 2500)")
    parser.add_argument("--objects", type=int, default=10, help="random objects per training scene")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/train"))
    parser.add_argument("--record", metavar="NAME", help="also record the training run to bags/NAME.mcap")
    parser.add_argument("--graph-log", type=pathlib.Path, help="write the nodes' output to this file")
    parser.add_argument("--inprocess", action="store_true",
                        help="run the same libraries in this process instead of through the node graph (faster)")
    parser.add_argument("--minutes", type=float, help="--inprocess: stop (and save) after this wall-clock time")
    parser.add_argument("--checkpoint-every", type=int, default=100,
                        help="--inprocess: save <out>/checkpoints/latest.pt every this many iterations")
    parser.add_argument("--threads", type=int, default=2, help="--inprocess/--bags: torch CPU threads")
    parser.add_argument("--learning-rate", type=float, help="--inprocess/--bags: override config/policy.yaml")
    parser.add_argument("--object-mask", action=argparse.BooleanOptionalAction, default=None,
                        help="--inprocess/--bags: act only at or near objects (default: config/policy.yaml)")
    parser.add_argument("--bags", type=pathlib.Path, nargs="+", metavar="BAG",
                        help="train offline on the transitions recorded in these MCAP bags")
    parser.add_argument("--weights", type=pathlib.Path, help="--bags: start from this checkpoint")
    parser.add_argument("--epochs", type=int, default=3, help="--bags: passes over the training part")
    parser.add_argument("--max-transitions", type=int, metavar="N",
                        help="--bags: use only the first N transitions of each bag")
    parser.add_argument("--holdout", type=float, default=0.25,
                        help="--bags: fraction of each bag's transitions (its last ones) held back for testing")
    return parser


def read_log(path: pathlib.Path) -> list[dict]:
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            break  # a line cut by a kill: everything before it is good
    return rows


def plot_training(rows: list[dict], path: pathlib.Path, window: int = 200) -> None:
    """Trailing-window grasp success and push-then-grasp success over training steps (Fig. 4)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    grasps = [(r["iteration"], r["grasp_success"]) for r in rows if r["primitive"] == 1]
    after_push = [(r["iteration"], r["grasp_success"]) for prev, r in zip(rows, rows[1:])
                  if r["primitive"] == 1 and prev["primitive"] == 0 and prev.get("episode") == r.get("episode")]

    def trailing(points):
        xs, ys = [], []
        for i, (it, _) in enumerate(points):
            recent = [s for jt, s in points[: i + 1] if jt > it - window]
            xs.append(it)
            ys.append(100.0 * sum(recent) / len(recent))
        return xs, ys

    fig, ax = plt.subplots(figsize=(7, 4))
    for points, label in ((grasps, "grasp success"), (after_push, "push-then-grasp success")):
        if points:
            ax.plot(*trailing(points), label=label)
    ax.set_xlabel("training step")
    ax.set_ylabel(f"% (trailing {window} steps)")
    ax.set_ylim(0, 100)
    ax.legend(loc="lower right")
    ax.set_title("VPG-ROS training")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.bags:
        from vpg_bringup.offline_train import train_offline
        return train_offline(args)
    if args.inprocess:
        from vpg_bringup.inprocess_train import train_inprocess
        return train_inprocess(args)
    from vpg_bringup.graph_client import GraphClient, GraphUnavailable
    from vpg_bringup.graph_process import launched_graph
    from vpg_bringup.run_loop import run_episode

    args.out.mkdir(parents=True, exist_ok=True)
    log_path = args.out / "train_log.jsonl"
    rows = read_log(log_path)
    iteration = rows[-1]["iteration"] if rows else 0
    episode = rows[-1]["episode"] + 1 if rows else 0
    if iteration >= args.iterations:
        print(f"vpg train: {log_path} already holds {iteration} iterations (>= --iterations)", file=sys.stderr)
        plot_training(rows, args.out / "train_curve.png")
        return 0
    if rows:
        print(f"vpg train: resuming at iteration {iteration}, episode {episode}", file=sys.stderr)
    # weights= (empty): train from the seeded initial network, not from config/policy.yaml's shipped weights.
    params = [f"policy_node:method={args.method}", "policy_node:training=true", "policy_node:weights=",
              f"policy_node:checkpoint_dir={(args.out / 'checkpoints').resolve()}", "policy_node:resume=true"]
    stop = {"requested": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(requested=True))
    started = time.monotonic()
    first_iteration = iteration
    log_file = open(log_path, "a")
    graph_log = open(args.graph_log, "w") if args.graph_log else None

    def on_step(record, outcome):
        nonlocal iteration
        iteration += 1
        row = {"iteration": iteration, "episode": episode, "primitive": outcome.primitive,
               "grasp_success": bool(outcome.grasp_success), "change_detected": bool(outcome.change_detected),
               "reward": outcome.reward, "explored": bool(outcome.explored), "q_value": outcome.q_value,
               "ok": outcome.ok, "wall_s": round(time.monotonic() - started, 2)}
        log_file.write(json.dumps(row) + "\n")
        log_file.flush()
        rate = (iteration - first_iteration) / max(time.monotonic() - started, 1e-6)
        eta = (args.iterations - iteration) / rate if rate > 0 else float("inf")
        done = iteration / args.iterations
        bar = "#" * int(30 * done) + "-" * (30 - int(30 * done))
        print(f"\r[{bar}] {iteration}/{args.iterations} ETA {eta / 60:5.1f} min", end="", file=sys.stderr, flush=True)
        if iteration >= args.iterations or stop["requested"]:
            raise KeyboardInterrupt

    try:
        with launched_graph("sim", params=params, record=args.record, log_stream=graph_log):
            client = GraphClient()
            try:
                client.wait_for_graph(timeout_s=180)
                while iteration < args.iterations:
                    run_episode(client, "train", args.objects, "", args.seed + episode, explore=True,
                                reset_weights=False, on_step=on_step)
                    episode += 1
            except KeyboardInterrupt:
                pass
            finally:
                client.close()
    except (GraphUnavailable, RuntimeError) as error:
        print(f"\nvpg train: {error}", file=sys.stderr)
        return 1
    finally:
        log_file.close()
        if graph_log:
            graph_log.close()
    rows = read_log(log_path)
    plot_training(rows, args.out / "train_curve.png")
    print(f"\nvpg train: {iteration} iterations; log {log_path}, curve {args.out / 'train_curve.png'}, "
          f"checkpoints {args.out / 'checkpoints'}", file=sys.stderr)
    return 0
