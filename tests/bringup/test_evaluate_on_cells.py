"""How `vpg evaluate --cells N` shares the runs (evaluation.evaluate_on_cells), on hand-made cells
whose every grasp holds: the runs and seeds of a one-cell evaluation, in run order, each naming the
cell that ran it; a cell that fails hands its run to the others; every cell failing is an error.
The graph itself is driven in tests/bringup/test_fleet_graph.py."""
import threading

import pytest

from vpg_bringup.episode import EpisodeStep
from vpg_bringup.evaluation import EvaluationCell, Scenario, evaluate_on_cells
from vpg_perception.task import Primitive


class HandMadeCell:
    """A scene of ``num_objects`` that one grasp each clears; raises on the seeds in ``dies_on``."""

    def __init__(self, dies_on=(), wait_for: threading.Event | None = None):
        self.dies_on = set(dies_on)
        self.wait_for = wait_for
        self.died = threading.Event()
        self.left = 0
        self.seeds: list[int] = []

    def reset(self, num_objects, test_case, seed):
        if self.wait_for is not None:
            self.wait_for.wait(timeout=30)
        if seed in self.dies_on:
            self.died.set()
            raise ConnectionError(f"cell gone at seed {seed}")
        self.seeds.append(seed)
        self.left = num_objects
        return num_objects

    def observe(self):
        return None

    def step(self, decision):
        self.left -= 1
        return EpisodeStep(Primitive.GRASP, True, True, 1.0, objects_left=self.left)


class GreedyAgent:
    def reset_weights(self):
        pass

    def choose(self, observation, explore):
        return None

    def learn(self, step, decision):
        pass


SCENARIOS = [Scenario("random-2", 2, ""), Scenario("random-1", 1, "")]


def test_runs_and_seeds_are_those_of_one_cell_in_run_order_each_naming_its_cell():
    cells = [EvaluationCell(f"cell_{k}", HandMadeCell(), GreedyAgent()) for k in (1, 2)]
    records = evaluate_on_cells(cells, SCENARIOS, runs=3, seed=10, progress=open("/dev/null", "w"))
    assert list(records) == ["random-2", "random-1"]
    for name, runs in records.items():
        assert [r.seed for r in runs] == [10, 11, 12]
        assert all(r.complete and r.scenario == name for r in runs)
    ran_by = [r.cell for runs in records.values() for r in runs]
    assert set(ran_by) <= {"cell_1", "cell_2"} and len(ran_by) == 6
    assert sorted(cells[0].cell.seeds + cells[1].cell.seeds) == sorted([10, 11, 12] * 2)


def test_a_cell_that_fails_hands_its_run_to_the_others():
    # cell_2 dies on the first run it takes; cell_1 holds its first run until then.
    dying = HandMadeCell(dies_on={10, 11, 12})
    healthy = HandMadeCell(wait_for=dying.died)
    cells = [EvaluationCell("cell_1", healthy, GreedyAgent()), EvaluationCell("cell_2", dying, GreedyAgent())]
    records = evaluate_on_cells(cells, SCENARIOS[:1], runs=3, seed=10, progress=open("/dev/null", "w"))
    runs = records["random-2"]
    assert [r.seed for r in runs] == [10, 11, 12] and {r.cell for r in runs} == {"cell_1"}
    assert dying.died.is_set() and sorted(healthy.seeds) == [10, 11, 12]


def test_every_cell_failing_is_an_error_naming_each():
    cells = [EvaluationCell(f"cell_{k}", HandMadeCell(dies_on={0, 1}), GreedyAgent()) for k in (1, 2)]
    with pytest.raises(RuntimeError, match="every cell failed with 2 of 2 runs left.*cell_1.*cell gone"):
        evaluate_on_cells(cells, SCENARIOS[1:], runs=2, seed=0, progress=open("/dev/null", "w"))
