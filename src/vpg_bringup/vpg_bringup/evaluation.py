"""Test runs and their reports, for either backend: the scenarios, the runs (``episode.run_episode``
greedy, weights reset before each), the paper's metrics and evaluation.{json,md,png}.

The metrics follow the original VPG code (evaluate.py): completion = complete runs / runs; grasp
success = mean over complete runs of successes / grasp attempts; action efficiency = mean over
complete runs of N / actions.
"""
from __future__ import annotations

import dataclasses
import json
import pathlib
import sys
import threading
import time
from typing import Iterable, NamedTuple

from vpg_bringup.episode import Agent, Cell, OnStep, RunRecord, run_episode


class Scenario(NamedTuple):
    """A named scene source: a seeded random drop of ``num_objects``, a ``test_case`` file, or a
    generated packed scene (``test_case`` "packed", from each run's seed)."""

    name: str
    num_objects: int
    test_case: str


# ``vpg evaluate --scenario`` names, in the order their scenarios are listed.
SCENARIO_KINDS = ("random", "test-cases", "packed", "packed-cases")


def scenarios(random_objects: int | None, test_cases: pathlib.Path | None, max_cases: int | None = None,
              default_random: int = 30, kinds: Iterable[str] = ()) -> list[Scenario]:
    """The scenarios of an evaluation; with no ``random_objects``, ``test_cases`` or ``kinds``,
    random-30 and the shipped test cases (the paper's protocol).

    ``kinds`` (``SCENARIO_KINDS``): "random" a random drop of ``random_objects`` (default
    ``default_random``); "test-cases" every file of ``test_cases`` (default the shipped upstream
    cases); "packed" a packed scene generated from each run's seed; "packed-cases" one scenario per
    shipped packed file. ``random_objects`` or ``test_cases`` given stand for their kind too.
    ``max_cases``: only the first K files of each folder.
    """
    kinds = set(kinds)
    unknown = kinds - set(SCENARIO_KINDS)
    if unknown:
        raise ValueError(f"unknown scenario {', '.join(sorted(unknown))}: choose from {', '.join(SCENARIO_KINDS)}")
    if random_objects is not None:
        kinds.add("random")
    if test_cases is not None:
        kinds.add("test-cases")
    if not kinds:
        kinds = {"random", "test-cases"}
    out = []
    if "random" in kinds:
        n = random_objects if random_objects is not None else default_random
        out.append(Scenario(f"random-{n}", n, ""))
    if "test-cases" in kinds:
        from vpg_sim_bridge.test_cases import test_cases_dir
        folder = pathlib.Path(test_cases or test_cases_dir())
        files = sorted(folder.glob("*.txt"))
        if not files:
            raise FileNotFoundError(f"no test-case .txt files in {folder}")
        for path in files[:max_cases] if max_cases else files:
            out.append(Scenario(path.stem, 0, str(path.resolve())))
    if "packed" in kinds:
        out.append(Scenario("packed", 0, "packed"))
    if "packed-cases" in kinds:
        from vpg_sim_bridge.test_cases import packed_cases_dir, packed_test_cases
        files = packed_test_cases()
        if not files:
            raise FileNotFoundError(f"no packed-*.txt files in {packed_cases_dir()}: this vpg_sim_bridge install "
                                    "lacks its package data; reinstall it (`make setup`)")
        # By bare name: sim_node finds the shipped packed cases under its own install (its roots).
        for path in files[:max_cases] if max_cases else files:
            out.append(Scenario(path.stem, 0, path.name))
    return out


def run_line(done: int, total: int, started: float, record: RunRecord) -> str:
    """The progress line of a finished run: count, ETA from the mean run so far, cell, outcome."""
    eta = (time.monotonic() - started) / done * (total - done)
    who = f"{record.cell}: " if record.cell else ""
    return (f"[evaluate {done}/{total}, ETA {eta / 60:.1f} min] {who}{record.scenario} seed {record.seed}: "
            f"{record.grasp_successes}/{record.num_objects} objects in {record.actions} actions "
            f"({record.grasp_attempts} grasps), {record.end_reason}")


def evaluate(cell: Cell, agent: Agent, scenario_list: Iterable[Scenario], runs: int, seed: int,
             max_no_change: int = 10, progress=None, on_step: OnStep | None = None,
             learn_online: bool = False) -> dict[str, list[RunRecord]]:
    """``runs`` test runs per scenario, run i with seed ``seed + i``; a progress line per run.
    ``on_step(record, step, decision)`` after each action (``episode.run_episode``'s hook: a recorder).
    ``learn_online``: the agent learns from each test action (the original VPG's test protocol,
    with the weights reset before every run as always); off, the weights stay as loaded."""
    # Looked up per call, not bound at import: a caller (or pytest) may have replaced sys.stderr since.
    progress = sys.stderr if progress is None else progress
    scenario_list = list(scenario_list)
    records: dict[str, list[RunRecord]] = {}
    total = len(scenario_list) * runs
    started = time.monotonic()
    done = 0
    for name, num_objects, test_case in scenario_list:
        for i in range(runs):
            record = run_episode(cell, agent, name, num_objects, test_case, seed + i, explore=False,
                                 train=learn_online, reset_weights=True, max_no_change=max_no_change, on_step=on_step)
            records.setdefault(name, []).append(record)
            done += 1
            print(run_line(done, total, started, record), file=progress, flush=True)
    return records


@dataclasses.dataclass(frozen=True)
class EvaluationCell:
    """One cell of a fleet graph as an evaluation drives it (``evaluate_on_cells``)."""

    name: str
    cell: Cell
    agent: Agent


def evaluate_on_cells(cells: list[EvaluationCell], scenario_list: Iterable[Scenario], runs: int, seed: int,
                      max_no_change: int = 10, progress=None) -> dict[str, list[RunRecord]]:
    """``evaluate`` spread over the cells of a fleet graph (`vpg evaluate --cells N`): every cell
    takes the next run not yet taken, so the runs and their seeds are those of a one-cell
    evaluation, each record names the cell that ran it, and the records come back in run order
    whichever cell finished first. The policy is shared and does not learn, so a weight reset at
    the start of one cell's run (the test protocol) leaves the other cells' runs as they were.

    A cell that fails (its nodes died) is reported and takes no more runs; its run in hand goes
    back to the others. RuntimeError when every cell failed with runs left."""
    progress = sys.stderr if progress is None else progress
    scenario_list = list(scenario_list)
    # Runs not yet taken, in run order; a failing cell puts its run back at the front. Under ``lock``.
    jobs = [(k, i, name, num_objects, test_case)
            for k, (name, num_objects, test_case) in enumerate(scenario_list) for i in range(runs)]
    total = len(jobs)
    done: dict[tuple[int, int], RunRecord] = {}
    failures: dict[str, str] = {}
    lock = threading.Lock()
    started = time.monotonic()
    in_hand = [0]

    def next_job():
        """The next run, or None once none is left nor in another cell's hands (a failing cell puts
        its run back, so an idle cell waits while others still run)."""
        while True:
            with lock:
                if jobs:
                    in_hand[0] += 1
                    return jobs.pop(0)
                if in_hand[0] == 0:
                    return None
            time.sleep(0.2)

    def worker(ec: EvaluationCell) -> None:
        while True:
            job = next_job()
            if job is None:
                return
            k, i, name, num_objects, test_case = job
            try:
                record = run_episode(ec.cell, ec.agent, name, num_objects, test_case, seed + i, explore=False,
                                     train=False, reset_weights=True, max_no_change=max_no_change)
            except Exception as error:  # this cell is out; its run goes back to the others
                with lock:
                    jobs.insert(0, job)
                    in_hand[0] -= 1
                    failures[ec.name] = str(error) or type(error).__name__
                    print(f"vpg evaluate: {ec.name} stopped: {failures[ec.name]}; its run {name} seed {seed + i} "
                          "goes to another cell", file=progress, flush=True)
                return
            record.cell = ec.name
            with lock:
                in_hand[0] -= 1
                done[(k, i)] = record
                print(run_line(len(done), total, started, record), file=progress, flush=True)

    threads = [threading.Thread(target=worker, args=(ec,), name=ec.name, daemon=True) for ec in cells]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    if len(done) < total:
        raise RuntimeError(f"every cell failed with {total - len(done)} of {total} runs left: "
                           + "; ".join(f"{n}: {why}" for n, why in failures.items()))
    records: dict[str, list[RunRecord]] = {}
    for (k, i) in sorted(done):
        records.setdefault(scenario_list[k].name, []).append(done[(k, i)])
    return records


@dataclasses.dataclass
class ScenarioMetrics:
    scenario: str
    runs: int
    complete_runs: int
    completion: float
    grasp_success: float
    action_efficiency: float
    grasp_attempts: int
    grasp_successes: int
    actions: int
    # Over all runs: pushes per run, and grasps right after a push that held (%, None with none).
    pushes_per_run: float = 0.0
    grasps_after_push: int = 0
    push_then_grasp_success: float | None = None
    contact_stops: int = 0

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def scenario_metrics(scenario: str, records: Iterable[RunRecord]) -> ScenarioMetrics:
    """The paper's three metrics, in percent, over the runs of one scenario."""
    records = list(records)
    complete = [r for r in records if r.complete]
    grasp_rates = [r.grasp_successes / r.grasp_attempts for r in complete if r.grasp_attempts]
    efficiencies = [r.num_objects / r.actions for r in complete if r.actions]
    after_push = sum(r.grasps_after_push for r in records)
    return ScenarioMetrics(
        scenario=scenario,
        runs=len(records),
        complete_runs=len(complete),
        completion=100.0 * len(complete) / len(records) if records else 0.0,
        grasp_success=100.0 * sum(grasp_rates) / len(grasp_rates) if grasp_rates else 0.0,
        action_efficiency=100.0 * sum(efficiencies) / len(efficiencies) if efficiencies else 0.0,
        grasp_attempts=sum(r.grasp_attempts for r in records),
        grasp_successes=sum(r.grasp_successes for r in records),
        actions=sum(r.actions for r in records),
        pushes_per_run=sum(r.pushes for r in records) / len(records) if records else 0.0,
        grasps_after_push=after_push,
        push_then_grasp_success=(100.0 * sum(r.grasp_successes_after_push for r in records) / after_push
                                 if after_push else None),
        contact_stops=sum(r.contact_stops for r in records),
    )


def markdown_table(rows: Iterable[tuple[str, ScenarioMetrics]]) -> str:
    lines = ["| method | scenario | runs | completion % | grasp success % | action efficiency % | pushes / run | "
             "push-then-grasp % |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for method, m in rows:
        after_push = "-" if m.grasps_after_push == 0 else f"{m.push_then_grasp_success:.1f}"
        # Grasp success and efficiency are the paper's, over complete runs only: with none there is
        # no figure, and 0.0 would read as every grasp failed.
        grasp, efficiency = (("-", "-") if m.complete_runs == 0
                             else (f"{m.grasp_success:.1f}", f"{m.action_efficiency:.1f}"))
        lines.append(f"| {method} | {m.scenario} | {m.runs} | {m.completion:.1f} | {grasp} | "
                     f"{efficiency} | {m.pushes_per_run:.1f} | {after_push} |")
    return "\n".join(lines)


def write_reports(out: pathlib.Path, method: str, records: dict[str, list[RunRecord]], extra: dict) -> dict:
    """evaluation.json (summary, metrics, every run), evaluation.md (the table), evaluation.png."""
    out.mkdir(parents=True, exist_ok=True)
    metrics = {name: scenario_metrics(name, runs) for name, runs in records.items()}
    summary = {
        "method": method,
        **extra,
        "scenarios": {name: m.as_dict() for name, m in metrics.items()},
        "runs": {name: [r.as_dict() for r in runs] for name, runs in records.items()},
    }
    (out / "evaluation.json").write_text(json.dumps(summary, indent=2))
    table = markdown_table((method, m) for m in metrics.values())
    (out / "evaluation.md").write_text(f"# Evaluation ({method})\n\n{table}\n")
    plot_metrics(out / "evaluation.png", method, metrics)
    return summary


def plot_metrics(path: pathlib.Path, method: str, metrics: dict[str, ScenarioMetrics]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = list(metrics)
    fig, ax = plt.subplots(figsize=(max(6, 0.7 * len(names) + 3), 4))
    width = 0.27
    for k, (key, label) in enumerate([("completion", "completion"), ("grasp_success", "grasp success"),
                                      ("action_efficiency", "action efficiency")]):
        ax.bar([i + (k - 1) * width for i in range(len(names))], [getattr(metrics[n], key) for n in names],
               width, label=label)
    ax.set_xticks(range(len(names)), names, rotation=45, ha="right")
    ax.set_ylabel("%")
    ax.set_ylim(0, 105)
    ax.set_title(f"VPG-ROS evaluation: {method}")
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
