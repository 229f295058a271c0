"""Scene choices of ``vpg evaluate`` and ``vpg train``: the scenario lists the options give, the
seeded random/packed mix of training episodes (resumable: episode k's scene depends on the seed and
k alone), and bad combinations refused with exit 2 before anything starts."""
import json
import uuid

import numpy as np
import pytest

from vpg_bringup import evaluate_cli, evaluation, train_cli, training
from vpg_sim_bridge.test_cases import packed_test_cases, resolve_test_case, shipped_test_case_roots, test_cases_dir

UPSTREAM = sorted(p.stem for p in test_cases_dir().glob("*.txt"))
PACKED_FILES = [p.stem for p in packed_test_cases()]


def names(scenario_list):
    return [s.name for s in scenario_list]


def scenarios_of(*argv):
    args = evaluate_cli.build_parser().parse_args(list(argv))
    return evaluation.scenarios(args.random, args.test_cases, args.max_cases, kinds=args.scenario or ())


def test_without_scenario_options_the_papers_scenarios_stay():
    assert names(scenarios_of()) == ["random-30", *UPSTREAM]
    assert names(scenarios_of("--random", "5")) == ["random-5"]
    assert names(scenarios_of("--test-cases", str(test_cases_dir()), "--max-cases", "2")) == UPSTREAM[:2]


def test_scenario_options_add_their_kinds_in_a_fixed_order():
    assert scenarios_of("--scenario", "packed") == [evaluation.Scenario("packed", 0, "packed")]
    assert names(scenarios_of("--scenario", "packed-cases")) == PACKED_FILES
    assert names(scenarios_of("--scenario", "packed-cases", "--scenario", "random", "--random", "4")) == \
        ["random-4", *PACKED_FILES]
    # --random with a --scenario adds the random scenario too; a kind named twice is listed once.
    assert names(scenarios_of("--scenario", "packed", "--random", "3", "--scenario", "packed")) == ["random-3", "packed"]
    assert names(scenarios_of("--scenario", "random")) == ["random-30"]
    assert names(scenarios_of("--scenario", "test-cases", "--scenario", "packed-cases", "--max-cases", "1")) == \
        [UPSTREAM[0], PACKED_FILES[0]]
    # Packed cases go by bare name, which sim_node's /sim/reset finds under its shipped roots too.
    for scenario in scenarios_of("--scenario", "packed-cases"):
        assert scenario.num_objects == 0 and "/" not in scenario.test_case
        assert resolve_test_case(scenario.test_case, shipped_test_case_roots()).name == scenario.test_case
    with pytest.raises(ValueError, match="unknown scenario bogus.*packed-cases"):
        evaluation.scenarios(None, None, kinds=["bogus"])


def test_the_packed_scenario_runs_a_new_packed_scene_per_seed():
    """evaluate() resets the cell to test_case "packed" with seed + i, as it does for random drops."""
    from vpg_sim_bridge.scenes import plan_scene
    from vpg_perception.cell_config import find_config_dir, load_cell_config
    workspace = load_cell_config(find_config_dir() / "sim_cell.yaml").workspace
    (packed,) = scenarios_of("--scenario", "packed")
    plans = [plan_scene(workspace, packed.num_objects, packed.test_case, seed) for seed in (0, 1, 2)]
    assert all(not p.dropped for p in plans)
    assert len({tuple(o.position for o in p.objects) for p in plans}) == 3


@pytest.mark.parametrize("argv, message", [
    (["--scenario", "bogus"], "--scenario: invalid choice"),
    (["--scenario"], "--scenario: expected one argument"),
])
def test_evaluate_refuses_unknown_scenarios_with_exit_2(argv, message, capsys, tmp_path):
    with pytest.raises(SystemExit) as stop:
        evaluate_cli.main([*argv, "--out", str(tmp_path / "out")])
    assert stop.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_evaluate_inprocess_never_overwrites_a_recording(capsys, tmp_path):
    from vpg_bringup.policy_settings import repo_root
    name = f"test-existing-{uuid.uuid4().hex[:8]}"
    bag = repo_root() / "bags" / f"{name}.mcap"
    bag.write_bytes(b"keep me")
    try:
        assert evaluate_cli.main(["--inprocess", "--scenario", "packed", "--record", name,
                                  "--out", str(tmp_path / "out")]) == 2
        assert "exists" in capsys.readouterr().err
        assert bag.read_bytes() == b"keep me"
    finally:
        bag.unlink()


def test_help_texts_say_what_the_scenario_options_do(capsys):
    with pytest.raises(SystemExit):
        evaluate_cli.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for phrase in ("packed = a packed scene generated from each run's seed", "packed-cases = one scenario per shipped",
                   "with --inprocess /vpg/heightmap, the wrench, /sim/contacts"):
        assert phrase in text
    with pytest.raises(SystemExit):
        train_cli.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for phrase in ("random = random drops of --objects (the paper's protocol, default)",
                   "mixed = each episode packed with probability --packed-fraction", "share of packed episodes"):
        assert phrase in text


@pytest.mark.parametrize("argv, message", [
    (["--scenario", "random", "--packed-fraction", "0.3"], "--packed-fraction applies to --scenario mixed only"),
    (["--packed-fraction", "0.3"], "--packed-fraction applies to --scenario mixed only"),
    (["--scenario", "mixed", "--packed-fraction", "1.5"], "--packed-fraction: 1.5 must be between 0 and 1"),
    (["--scenario", "mixed", "--packed-fraction", "0"], "--packed-fraction: 0 must be between 0 and 1"),
    (["--scenario", "sometimes"], "--scenario: invalid choice"),
    (["--scenario", "packed", "--bags", "x.mcap"], "--scenario chooses the scenes of training in the cell"),
])
def test_train_refuses_bad_scene_options_with_exit_2(argv, message, capsys, tmp_path):
    with pytest.raises(SystemExit) as stop:
        train_cli.main([*argv, "--out", str(tmp_path / "out")])
    assert stop.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def run_of(scenario, fraction=training.DEFAULT_PACKED_FRACTION, seed=7, objects=10):
    return training.TrainingRun(100, objects, seed, scenario=scenario, packed_fraction=fraction)


def test_training_scenes_default_to_random_drops_and_packed_means_every_episode():
    args = train_cli.build_parser().parse_args([])
    assert args.scenario == training.RANDOM and args.packed_fraction is None
    for k in range(20):
        assert training.episode_scene(run_of("random", objects=3), k) == training.EpisodeScene("random", 3, "", 7 + k)
        assert training.episode_scene(run_of("packed"), k) == training.EpisodeScene("packed", 0, "packed", 7 + k)
    assert training.scenario_summary(run_of("random")) == {"scenario": "random", "packed_fraction": 0.0,
                                                           "packed_requests": ["packed"]}
    assert training.scenario_summary(run_of("packed")) == {"scenario": "packed", "packed_fraction": 1.0,
                                                           "packed_requests": ["packed"]}
    assert training.scenario_summary(run_of("mixed", 0.25)) == {"scenario": "mixed", "packed_fraction": 0.25,
                                                                "packed_requests": ["packed"]}


def test_packed_episodes_draw_their_request_without_moving_the_packed_random_draw():
    one = training.TrainingRun(10, 10, 3, scenario="mixed", packed_fraction=0.5)
    two = training.TrainingRun(10, 10, 3, scenario="mixed", packed_fraction=0.5,
                               packed_requests=("packed", "packed:locked_grid"))
    first, second = ([training.episode_scene(run, k) for k in range(60)] for run in (one, two))
    assert [s.kind for s in first] == [s.kind for s in second]
    assert {s.test_case for s in first if s.kind == "packed"} == {"packed"}
    assert {s.test_case for s in second if s.kind == "packed"} == {"packed", "packed:locked_grid"}
    # Resume-safe: episode k's request depends on the seed and k alone.
    assert [training.episode_scene(two, k) for k in range(30, 60)] == second[30:]
    with pytest.raises(ValueError, match="packed:<family>"):
        training.TrainingRun(10, 10, 3, scenario="mixed", packed_requests=("packed:no_such_family",))
    with pytest.raises(ValueError, match="scenario must be one of random, packed, mixed"):
        run_of("sometimes")


def test_the_mixed_draw_follows_the_fraction_and_depends_on_seed_and_episode_only():
    kinds = [training.episode_scene(run_of("mixed", 0.3), k).kind for k in range(2000)]
    assert abs(kinds.count("packed") / len(kinds) - 0.3) < 0.04
    # Episode k alone (as a resumed run asks for it) is what the whole sequence had at k.
    for k in (0, 1, 17, 999, 1999):
        assert training.episode_scene(run_of("mixed", 0.3), k).kind == kinds[k]
    again = [training.episode_scene(run_of("mixed", 0.3), k).kind for k in range(2000)]
    assert again == kinds
    other_seed = [training.episode_scene(run_of("mixed", 0.3, seed=8), k).kind for k in range(2000)]
    assert other_seed != kinds
    # The draw comes from numpy's default_rng(seed): the k-th uniform number against the fraction.
    draws = np.random.default_rng(7).random(50)
    assert [training.episode_scene(run_of("mixed", 0.3), k).kind == "packed" for k in range(50)] == list(draws < 0.3)
    for k in range(50):
        scene = training.episode_scene(run_of("mixed", 0.3), k)
        assert scene.seed == 7 + k
        assert (scene.num_objects, scene.test_case) == ((0, "packed") if scene.kind == "packed" else (10, ""))


@pytest.mark.slow
def test_packed_training_and_a_recorded_inprocess_evaluation(tmp_path, capsys):
    """vpg train --scenario mixed logs each row's scene kind and records the mix; resumed, it goes
    on with the draws of the later episodes; vpg evaluate --inprocess --record writes the bag."""
    from vpg_bringup.inprocess.policy import export_weights
    from vpg_bringup.policy_settings import repo_root
    from vpg_executor.bag_cli import bag_info
    out = tmp_path / "train"
    common = ["--inprocess", "--objects", "2", "--out", str(out), "--object-mask", "--checkpoint-every", "1",
              "--scenario", "mixed", "--packed-fraction", "0.5", "--seed", "8"]
    assert train_cli.main(["--iterations", "1", *common]) == 0
    assert train_cli.main(["--iterations", "2", *common]) == 0  # resumes at a new episode
    rows = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [1, 2]
    run = training.TrainingRun(2, 2, 8, scenario="mixed", packed_fraction=0.5)
    assert [r["scenario"] for r in rows] == [training.episode_scene(run, r["episode"]).kind for r in rows]
    assert [r["scenario"] for r in rows] == ["packed", "random"]  # default_rng(8): 0.33, 0.99
    config = json.loads((out / "train_config.json").read_text())
    assert (config["scenario"], config["packed_fraction"]) == ("mixed", 0.5)

    weights = export_weights(out / "checkpoints" / "latest.pt", tmp_path / "w.pt")
    name = f"test-eval-{uuid.uuid4().hex[:8]}"
    bag = repo_root() / "bags" / f"{name}.mcap"
    try:
        assert evaluate_cli.main(["--inprocess", "--weights", str(weights), "--scenario", "packed", "--runs", "1",
                                  "--max-no-change", "0", "--record", name, "--out", str(tmp_path / "eval"),
                                  "--json"]) == 0
        summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        actions = summary["scenarios"]["packed"]["actions"]
        assert actions >= 1
        topics = {t["topic"]: t["count"] for t in bag_info(bag)["topics"]}
        assert topics["/vpg/transitions"] == actions and topics["/vpg/heightmap"] >= actions + 1
        report = json.loads((tmp_path / "eval" / "evaluation.json").read_text())
        assert report["scenario_list"] == [{"name": "packed", "num_objects": 0, "test_case": "packed"}]
    finally:
        bag.unlink(missing_ok=True)


def test_learning_in_tests_is_an_inprocess_option(capsys):
    assert evaluate_cli.main(["--learn-online", "--scenario", "packed", "--runs", "1"]) == 2
    assert "--learn-online needs --inprocess" in capsys.readouterr().err
