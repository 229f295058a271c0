"""``vpg bag contacts`` on bags that InProcessRecorder wrote from steps carrying traces."""
import json
import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from conftest import node_env
from vpg_bringup.episode import EpisodeStep
from vpg_bringup.inprocess.recording import (CONTACTS_TOPIC, HEIGHTMAP_TOPIC, PHASE_TOPIC, WRENCH_TOPIC,
                                             InProcessRecorder)
from vpg_bringup.inprocess.trace import TraceSample, check_trace
from vpg_perception.cell_config import Workspace
from vpg_perception.heightmap import HeightmapData
from vpg_perception.task import Primitive
from vpg_policy.records import ActionChoice, ToolTarget
from vpg_sim_bridge.contacts import ContactSample

VPG = pathlib.Path(sys.executable).parent / "vpg"
TICK_NS = 8_333_333  # the in-process control period: two physics steps of 1/240 s
WORKSPACE = Workspace(-0.724, -0.276, -0.224, 0.224, -0.0001, 0.4)


def run_contacts(path, *extra):
    return subprocess.run([str(VPG), "bag", "contacts", str(path), *map(str, extra)], env=node_env(),
                          capture_output=True, text=True, timeout=120)


def heightmap(stamp_ns):
    return HeightmapData(np.zeros((8, 8, 3), np.uint8), np.zeros((8, 8), np.float32), 0.056, WORKSPACE,
                         int(stamp_ns))


def choice(primitive):
    return ActionChoice(int(primitive), 3, 4, 2, 0.785, ToolTarget(-0.5, 0.0, 0.02, 0.785, (1.0, 0.0, 0.0, 0.0)),
                        0.7, False, 0.2, 0.7)


class Score:
    """The executor's PrimitiveScore fields the recorder reads."""

    def __init__(self, max_force_n, contact_stop):
        self.max_force_n, self.contact_stop = max_force_n, contact_stop


def traced_step(start_ns, primitive, phases, touch=lambda phase, i: [], force=lambda phase, i: 0.0,
                success=False, ok=True):
    """An EpisodeStep whose trace, like InProcessCell's, has a sample at each phase start, one per
    control period of its ``phases`` ((name, samples)), and a closing "done"/"failed" sample."""
    trace, t = [], start_ns
    for name, count in phases:
        trace.append(TraceSample(t, int(primitive), name, np.zeros(6), []))
        for i in range(count):
            t += TICK_NS
            trace.append(TraceSample(t, int(primitive), name, np.array([force(name, i), 0, 0, 0, 0, 0.0]),
                                     [ContactSample(*pair) for pair in touch(name, i)]))
    trace.append(TraceSample(t, int(primitive), "done" if ok else "failed", np.zeros(6), []))
    step = EpisodeStep(Primitive(primitive), success, True, 1.0 if success else 0.5, 3, ok, "", 0.05 if success else 0.0,
                       heightmap(start_ns - 1_000_000), heightmap(t + 200_000_000),
                       Score(max(force(n, i) for n, c in phases for i in range(c)), False))
    step.trace = trace
    return step, choice(primitive)


def grasp_step(start_ns, neighbour_samples=0):
    def touch(phase, i):
        pairs = []
        if phase == "descend" and i < neighbour_samples:
            pairs.append(("object_2", "finger_right", 15.0))
        if phase == "descend" and i >= 20:
            pairs.append(("object_1", "finger_left", 6.0))
        if phase in ("close", "lift"):
            pairs += [("object_1", "finger_left", 40.0), ("object_1", "finger_right", 40.0), ("table", "finger_left", 3.0)]
        return pairs
    phases = [("approach", 50), ("open", 10), ("descend", 24), ("close", 30), ("lift", 30), ("drop", 50), ("retreat", 50)]
    return traced_step(start_ns, Primitive.GRASP, phases, touch, force=lambda phase, i: 6.0 if phase == "descend" else 0.0,
                       success=True)


def push_step(start_ns, over_samples=0):
    phases = [("close", 5), ("approach", 50), ("descend", 10), ("push", 40), ("lift", 10), ("retreat", 50)]
    return traced_step(start_ns, Primitive.PUSH, phases,
                       force=lambda phase, i: 90.0 if phase == "push" and 5 <= i < 5 + over_samples else 20.0)


def same_verdict(report, from_bag):
    """The in-memory report equals the CLI's JSON one (less what only the bag has)."""
    return json.loads(json.dumps(report.to_dict())) == {k: v for k, v in from_bag.items()
                                                         if k not in ("path", "complete", "messages")}


def record(path, steps):
    recorder = InProcessRecorder(path)
    for step, decision in steps:
        recorder.write_step(step, decision)
    stats = recorder.recorder.close()
    assert stats.total_dropped == 0
    return path


def test_a_clean_traced_run_passes(tmp_path):
    steps = [grasp_step(1_000_000_000, neighbour_samples=1), push_step(10_000_000_000)]
    path = record(tmp_path / "clean.mcap", steps)
    result = run_contacts(path, "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["ok"] and report["complete"] and report["violations"] == []
    assert (report["grasps_checked"], report["pushes_checked"], report["unsampled"]) == (1, 1, [])
    assert report["max_neighbour_force_n"] == 15.0 and report["max_target_force_n"] == 6.0
    assert report["max_push_force_n"] == 20.0
    grasp, push = report["primitives"]
    assert grasp["targets"] == ["object_1"] and grasp["grasp_success"] and grasp["outcome"] == "done"
    # The Transition's max_force / contact_stop came from the step's score.
    assert (grasp["transition_max_force_n"], push["transition_max_force_n"]) == (6.0, 20.0)
    assert push["contact_stop"] is False
    # Every trace sample became one contact and one wrench message; one phase message per change.
    samples = sum(len(s.trace) for s, _ in steps)
    assert report["messages"][CONTACTS_TOPIC] == report["messages"][WRENCH_TOPIC] == samples
    assert report["messages"][PHASE_TOPIC] == 8 + 7
    # The bag and the in-memory trace give the same verdict.
    assert same_verdict(check_trace([s for s, _ in steps]), report)
    text = run_contacts(path)
    assert text.returncode == 0 and "no collisions" in text.stdout and "1 grasps, 1 pushes" in text.stdout


def test_collisions_exit_1_with_each_one_listed(tmp_path):
    steps = [grasp_step(1_000_000_000, neighbour_samples=3), push_step(10_000_000_000, over_samples=5)]
    path = record(tmp_path / "collided.mcap", steps)
    result = run_contacts(path, "--json")
    assert result.returncode == 1, result.stderr
    report = json.loads(result.stdout)
    assert not report["ok"]
    assert [(v["kind"], v["body"], v["samples"], v["peak_force_n"]) for v in report["violations"]] == [
        ("neighbour", "object_2", 3, 15.0), ("push_force", "", 5, 90.0)]
    assert report["violations"][0]["duration_s"] == pytest.approx(2 * TICK_NS * 1e-9)
    # A higher limit clears both.
    assert run_contacts(path, "--contact-limit", 20, "--push-limit", 100).returncode == 0
    text = run_contacts(path)
    assert text.returncode == 1 and "COLLISIONS" in text.stdout and "object_2 (finger_right)" in text.stdout


def test_bad_bags_exit_2_and_say_what_is_missing(tmp_path):
    step, decision = grasp_step(1_000_000_000)
    step.trace = None
    path = record(tmp_path / "untraced.mcap", [(step, decision)])
    result = run_contacts(path)
    assert result.returncode == 2
    for topic in (PHASE_TOPIC, CONTACTS_TOPIC, WRENCH_TOPIC):
        assert topic in result.stderr
    assert run_contacts(tmp_path / "nothing.mcap").returncode == 2
    noise = tmp_path / "noise.mcap"
    noise.write_bytes(bytes(range(256)) * 10)
    result = run_contacts(noise)
    assert result.returncode == 2 and "not an MCAP file" in result.stderr


@pytest.mark.slow
def test_real_inprocess_steps_recorded_and_checked(tmp_path):
    """Three in-process actions of the shipped cell, traced, recorded and checked from the bag."""
    from vpg_bringup.episode import run_episode
    from vpg_bringup.inprocess.cell import InProcessCell
    from vpg_bringup.inprocess.policy import InProcessPolicy
    from vpg_bringup.policy_settings import make_policy_config
    path = tmp_path / "real.mcap"
    recorder = InProcessRecorder(path)
    steps = []

    def on_step(record_, step, decision):
        recorder.write_step(step, decision)
        steps.append(step)

    with InProcessCell(record_trace=True, restart_clock=True) as cell:
        policy = InProcessPolicy(make_policy_config("vpg", 0, {"device": "cpu", "use_object_mask": True}))
        run_episode(cell, policy, "trace", 4, "", 3, explore=True, train=False, reset_weights=False, max_actions=3,
                    on_step=on_step)
    assert recorder.recorder.close().total_dropped == 0
    assert steps and all(s.trace for s in steps)
    result = run_contacts(path, "--json")
    assert result.returncode in (0, 1), result.stderr
    report = json.loads(result.stdout)
    assert report["ok"] == (result.returncode == 0)
    assert report["grasps_checked"] == sum(s.primitive == Primitive.GRASP for s in steps)
    assert report["pushes_checked"] == sum(s.primitive == Primitive.PUSH for s in steps)
    assert [p["outcome"] for p in report["primitives"]] == ["done" if s.ok else "failed" for s in steps]
    for primitive, step in zip(report["primitives"], steps):
        if step.ok:  # every primitive that moved was sampled, and its Transition matched
            assert primitive["samples"] > 0 and primitive["transition_max_force_n"] is not None
            assert primitive["grasp_success"] in (None, step.grasp_success)
        assert math.isfinite(primitive["start_s"])
    assert same_verdict(check_trace(steps), report)


def log_times_and_heightmaps(path):
    """(log times in file order, header stamps of the /vpg/heightmap messages)."""
    from rclpy.serialization import deserialize_message
    from vpg_executor.recorder import read_messages
    from vpg_interfaces.msg import Heightmap
    log_times, heightmap_stamps = [], []
    for message in read_messages(path):
        log_times.append(message.log_time_ns)
        if message.topic == HEIGHTMAP_TOPIC:
            stamp = deserialize_message(message.data, Heightmap).header.stamp
            heightmap_stamps.append(stamp.sec * 1_000_000_000 + stamp.nanosec)
    return log_times, heightmap_stamps


def test_runs_that_restart_the_clock_are_checked_run_by_run(tmp_path):
    # An in-process evaluation restarts the clock at every run: the second run's stamps repeat
    # the first's. Each primitive keeps its own samples, phases and Transition.
    first = [grasp_step(1_000_000_000), push_step(10_000_000_000)]
    second = [grasp_step(1_000_000_000, neighbour_samples=3), push_step(10_000_000_000, over_samples=5)]
    path = record(tmp_path / "two_runs.mcap", first + second)
    result = run_contacts(path, "--json")
    assert result.returncode == 1, result.stderr
    report = json.loads(result.stdout)
    assert report["segments"] == 2 and report["incomplete"] == 0 and report["unsampled"] == []
    assert [(p["index"], p["segment"], p["primitive"], p["outcome"]) for p in report["primitives"]] == [
        (0, 0, "grasp", "done"), (1, 0, "push", "done"), (2, 1, "grasp", "done"), (3, 1, "push", "done")]
    assert [p["targets"] for p in report["primitives"]] == [["object_1"], [], ["object_1"], []]
    assert [p["transition_max_force_n"] for p in report["primitives"]] == [6.0, 20.0, 6.0, 90.0]
    assert [(v["primitive_index"], v["segment"], v["kind"], v["body"], v["samples"]) for v in report["violations"]] == [
        (2, 1, "neighbour", "object_2", 3), (3, 1, "push_force", "", 5)]
    # Nothing of the second run's pressed neighbour leaked into the first run's grasp.
    assert report["primitives"][0]["max_object_force_n"] == 0.0
    assert same_verdict(check_trace([s for s, _ in first + second]), report)
    # Every heightmap is in the bag, the second run's first too (its stamp repeats the first's),
    # and the log times run on through the restart.
    log_times, heightmap_stamps = log_times_and_heightmaps(path)
    assert heightmap_stamps == [stamp for s, _ in first + second for stamp in (s.before.stamp_ns, s.after.stamp_ns)]
    assert log_times == sorted(log_times)
    assert log_times[-1] == first[-1][0].after.stamp_ns + second[-1][0].after.stamp_ns - second[0][0].before.stamp_ns
    text = run_contacts(path)
    assert "2 segments" in text.stdout and "(segment 1)  grasp #2" in text.stdout


@pytest.mark.slow
def test_a_two_run_evaluation_is_checked_run_by_run(tmp_path):
    """Two runs of the packed scene with the shipped weights, as `vpg evaluate --inprocess --runs 2
    --record` records them: the guarded grasps press no neighbour, and every primitive is sampled."""
    from vpg_bringup import evaluation
    from vpg_bringup.evaluate_cli import inprocess_backend
    from vpg_bringup.policy_settings import existing_weights
    path = tmp_path / "evaluation.mcap"
    recorder = InProcessRecorder(path)
    steps, runs = [], []

    def on_step(run_record, step, decision):
        recorder.write_step(step, decision)
        if not runs or runs[-1] is not run_record:
            runs.append(run_record)
        steps.append((len(runs) - 1, step))

    with inprocess_backend(existing_weights(None, "vpg"), "vpg", record_trace=True) as (cell, agent):
        evaluation.evaluate(cell, agent, evaluation.scenarios(None, None, kinds=("packed",)), 2, 1000,
                            on_step=on_step)
    assert recorder.recorder.close().total_dropped == 0
    assert len(runs) == 2 and all(step.trace for _, step in steps)
    result = run_contacts(path, "--json")
    assert result.returncode == 0, result.stdout + result.stderr
    report = json.loads(result.stdout)
    assert report["ok"] and report["violations"] == [] and report["segments"] == 2
    assert report["unsampled"] == [] and report["incomplete"] == 0
    assert [(p["segment"], p["primitive"], p["outcome"]) for p in report["primitives"]] == [
        (run, step.primitive.name.lower(), "done" if step.ok else "failed") for run, step in steps]
    for primitive, (_, step) in zip(report["primitives"], steps):
        assert primitive["samples"] > 0
        assert primitive["transition_max_force_n"] == pytest.approx(getattr(step.score, "max_force_n", 0.0) or 0.0)
        assert primitive["grasp_success"] in (None, step.grasp_success)
        assert bool(primitive["targets"]) == bool(step.grasp_success)  # only a held object is a target
    assert same_verdict(check_trace([step for _, step in steps]), report)
    _, heightmap_stamps = log_times_and_heightmaps(path)
    assert len(heightmap_stamps) == len(steps) + len(runs)
