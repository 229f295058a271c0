"""The "no collisions" check on synthetic streams: what counts as a neighbour, how long is too long."""
import dataclasses
import json
import math

import pytest

from vpg_executor.contact_check import CONTROL_PERIOD_S, TransitionRecord, check_contacts

PHYSICS_STEP_S = 1.0 / 240.0
GRASP, PUSH = 1, 0
LIMIT_N, PUSH_LIMIT_N = 5.0, 60.0


def ticks(t0, t1):
    """Sample stamps at 125 Hz as the sim clock gives them: whole physics steps (8.33 ms apart)."""
    first = math.ceil(t0 / PHYSICS_STEP_S - 1e-9)
    return [k * PHYSICS_STEP_S for k in range(first, int(t1 / PHYSICS_STEP_S), 2) if k * PHYSICS_STEP_S > t0]


class Stream:
    """Phase, contact, wrench and transition records of a run, built primitive by primitive."""

    def __init__(self):
        self.phases, self.contacts, self.wrenches, self.transitions = [], [], [], []
        self.t = 0.0

    def primitive(self, kind, phases, touch=lambda phase, i: [], force=lambda phase, i: 0.0, end="done",
                  transition=None):
        """``phases``: (name, duration_s); ``touch``/``force``: contacts and |F| of the i-th sample of a phase."""
        for name, duration in phases:
            self.phases.append((self.t, kind, name))
            for i, t in enumerate(ticks(self.t, self.t + duration)):
                self.contacts.append((t, touch(name, i)))
                self.wrenches.append((t, force(name, i), 0.0, 0.0, 0.1, 0.0, 0.0))
            self.t += duration
        if end:
            self.phases.append((self.t, kind, end))
        if transition is not None:
            self.transitions.append(TransitionRecord(self.t + 0.3, kind, *transition))
        self.t += 0.5

    def grasp(self, neighbour_samples=0, neighbour_n=20.0, success=True, **kwargs):
        """Descends onto object_1 (finger_left lands on it), object_2 pressed by finger_right for the
        first ``neighbour_samples`` samples of the descent; both fingers hold object_1 in the lift."""
        def touch(phase, i):
            pairs = [("table", "finger_left", 80.0)] if phase == "descend" else []  # ground: never counts
            if phase == "descend" and 4 <= i:
                pairs.append(("object_1", "finger_left", 30.0))
            if phase == "descend" and i < neighbour_samples:
                pairs.append(("object_2", "finger_right", neighbour_n))
            if phase in ("close", "lift") and success:
                pairs += [("object_1", "finger_left", 40.0), ("object_1", "finger_right", 40.0)]
            return pairs
        phases = [("approach", 0.4), ("open", 0.1), ("descend", 0.2), ("close", 0.3), ("lift", 0.3)]
        phases += [("drop", 0.4)] if success else []
        phases += [("retreat", 0.4)]
        self.primitive(GRASP, phases, touch, transition=(success, 30.0, False), **kwargs)

    def push(self, over_samples=0, over_n=80.0, spike_n=0.0):
        """A push stroke pressing ``over_n`` for ``over_samples`` samples, plus one ``spike_n`` sample."""
        def force(phase, i):
            if phase == "push" and 3 <= i < 3 + over_samples:
                return over_n
            if phase == "push" and i == 20:
                return spike_n
            return 10.0 if phase in ("descend", "push") else 0.0
        self.primitive(PUSH, [("close", 0.2), ("approach", 0.4), ("descend", 0.2), ("push", 0.5), ("lift", 0.2),
                              ("retreat", 0.4)], force=force, transition=(False, 30.0, False))

    def check(self, **kwargs):
        return check_contacts(self.phases, self.contacts, self.wrenches, self.transitions, contact_limit_n=LIMIT_N,
                              push_limit_n=PUSH_LIMIT_N, **kwargs)


def test_a_clean_grasp_touches_only_its_target():
    s = Stream()
    s.grasp()
    report = s.check()
    assert report.ok and report.violations == []
    assert (report.grasps_checked, report.pushes_checked, report.unsampled) == (1, 0, [])
    (grasp,) = report.primitives
    assert grasp.targets == ("object_1",) and grasp.grasp_success and grasp.outcome == "done"
    # The target may be pressed (30 N) before the jaws close; the table (80 N) is no object.
    assert report.max_target_force_n == 30.0 and report.max_neighbour_force_n == 0.0
    assert grasp.transition_max_force_n == 30.0 and grasp.contact_stop is False


def test_a_neighbour_touched_for_one_or_two_samples_is_within_one_period():
    for samples in (1, 2):
        s = Stream()
        s.grasp(neighbour_samples=samples)
        report = s.check()
        assert report.ok, (samples, report.violations)
        assert report.max_neighbour_force_n == 20.0
        # Two samples are 8.33 ms apart (the clock moves in physics steps): not more than one period.
        assert ticks(0, 1)[1] - ticks(0, 1)[0] > CONTROL_PERIOD_S


def test_a_neighbour_touched_for_three_samples_is_a_collision():
    s = Stream()
    s.grasp(neighbour_samples=3)
    report = s.check()
    assert not report.ok and len(report.violations) == 1
    (v,) = report.violations
    assert (v.kind, v.body, v.links, v.phase, v.primitive, v.primitive_index) == (
        "neighbour", "object_2", ("finger_right",), "descend", "grasp", 0)
    assert v.samples == 3 and v.peak_force_n == 20.0
    assert v.duration_s == pytest.approx(4 * PHYSICS_STEP_S)
    descend_start = next(t for t, _, phase in s.phases if phase == "descend")
    assert v.time_s == ticks(descend_start, descend_start + 1.0)[0]  # the run starts with the descent
    # Below the limit the same touch is no collision.
    s = Stream()
    s.grasp(neighbour_samples=10, neighbour_n=LIMIT_N)
    assert s.check().ok


def test_a_push_past_the_force_limit_for_more_than_a_period():
    s = Stream()
    s.push(over_samples=4, spike_n=200.0)
    report = s.check()
    assert (report.grasps_checked, report.pushes_checked) == (0, 1)
    assert len(report.violations) == 1
    (v,) = report.violations
    assert (v.kind, v.body, v.phase, v.samples, v.peak_force_n) == ("push_force", "", "push", 4, 80.0)
    # The single 200 N sample is no violation but is the largest force.
    assert report.max_push_force_n == 200.0
    s = Stream()
    s.push(over_samples=1, spike_n=200.0)
    assert s.check().ok


def test_a_failed_grasp_has_no_target_so_any_pressed_object_counts():
    s = Stream()
    s.grasp(success=False)  # lands on object_1 for the rest of the descent, closes on nothing
    report = s.check()
    (grasp,) = report.primitives
    assert grasp.grasp_success is False and grasp.targets == ()
    assert [(v.kind, v.body) for v in report.violations] == [("untargeted", "object_1")]
    assert report.max_neighbour_force_n == 30.0


def test_grasp_success_comes_from_the_transition_else_the_drop_phase():
    s = Stream()
    s.grasp()
    s.transitions = []
    assert s.check().primitives[0].grasp_success and s.check().ok
    s.transitions = [TransitionRecord(s.t, GRASP, False)]
    report = s.check()
    assert report.primitives[0].grasp_success is False and not report.ok


def test_a_run_spans_approach_open_and_descend_but_stops_at_close():
    s = Stream()
    last_open = len(ticks(0.2, 0.3)) - 1
    # object_3 pressed through the last sample of open and the first two of the descent: one run;
    # then through the whole close, which is no checked phase.
    s.primitive(GRASP, [("approach", 0.2), ("open", 0.1), ("descend", 0.2), ("close", 0.2), ("lift", 0.1),
                        ("retreat", 0.1)],
                touch=lambda phase, i: [("object_3", "gripper_body", 9.0)]
                if (phase == "open" and i == last_open) or (phase == "descend" and i < 2) or phase == "close" else [])
    report = s.check()
    assert [(v.body, v.phase, v.samples) for v in report.violations] == [("object_3", "open", 3)]


def test_a_mixed_run_counts_each_primitive_and_a_cut_bag():
    s = Stream()
    s.grasp()
    s.push(over_samples=3)
    s.grasp(neighbour_samples=5, neighbour_n=12.0)
    s.primitive(GRASP, [("approach", 0.0)], end="failed")  # refused at once: nothing moved
    s.primitive(GRASP, [("approach", 0.1)], end="")  # the executor restarted: no end to this one
    s.primitive(PUSH, [("close", 0.1), ("approach", 0.3)], end="")  # the bag ends mid-push
    report = s.check()
    assert (report.grasps_checked, report.pushes_checked) == (4, 2)
    assert [p.outcome for p in report.primitives] == ["done", "done", "done", "failed", "incomplete", "incomplete"]
    assert report.unsampled == [3, 5]  # the refused grasp, and a push cut before its descent
    assert [(v.primitive_index, v.kind) for v in sorted(report.violations, key=lambda v: v.primitive_index)] == [
        (1, "push_force"), (2, "neighbour")]
    assert report.max_neighbour_force_n == 12.0 and report.max_push_force_n == 80.0
    d = json.loads(json.dumps(report.to_dict()))
    assert d["ok"] is False and d["incomplete"] == 2 and d["primitives"][5]["end_s"] is None
    assert len(d["violations"]) == 2


def test_a_sample_at_a_phase_change_counts_to_the_phase_before():
    # In-process, no time passes between the end of the descent and the "close" phase: the last
    # descent sample shares its stamp with the phase change and still belongs to the descent.
    phases = [(0.0, GRASP, "approach"), (0.1, GRASP, "descend"), (0.2, GRASP, "close"), (0.3, GRASP, "done")]
    contacts = [(t, [("object_2", "finger_left", 9.0)]) for t in (0.184, 0.192, 0.2)]
    report = check_contacts(phases, contacts, [], [], contact_limit_n=LIMIT_N)
    assert [v.samples for v in report.violations] == [3]


def test_bad_limits_are_refused():
    with pytest.raises(ValueError, match="positive"):
        check_contacts([], [], [], contact_limit_n=0.0)


def test_a_transition_stamped_as_the_next_primitive_starts_is_the_last_ones():
    # In-process the heightmap after a primitive, its Transition's stamp, is taken at the instant
    # the next primitive starts.
    s = Stream()
    s.grasp()
    s.t -= 0.5
    s.grasp(success=False)
    s.transitions = [TransitionRecord(s.phases[7][0], GRASP, True, 4.0), TransitionRecord(s.t, GRASP, False, 7.0)]
    assert s.phases[7][2] == "done" and s.phases[8][0] == s.phases[7][0]
    report = s.check()
    assert [p.transition_max_force_n for p in report.primitives] == [4.0, 7.0]
    assert [p.grasp_success for p in report.primitives] == [True, False]


def test_a_primitive_restarted_without_an_end_is_two():
    s = Stream()
    s.primitive(GRASP, [("approach", 0.2), ("open", 0.1)], end="")  # the executor restarted here
    s.grasp()
    report = s.check()
    assert [(p.outcome, p.grasp_success) for p in report.primitives] == [("incomplete", False), ("done", True)]
    assert report.primitives[0].end_s == report.primitives[1].start_s


def in_recording_order(*runs, lag_s=None):
    """The records of ``runs`` (Streams) as one recording, each record with its ``seq``: run after
    run, within a run by arrival (stamp + ``lag_s[stream]``: a graph recorder receives each topic
    with its own delay), phases first at equal times."""
    lag_s = lag_s or {}
    out = {"phases": [], "contacts": [], "wrenches": [], "transitions": []}
    seq = 0
    for run in runs:
        records = [(stream, r) for stream in out for r in getattr(run, stream)]
        arrival = [(r.t_s if stream == "transitions" else r[0]) + lag_s.get(stream, 0.0) for stream, r in records]
        order = sorted(range(len(records)), key=lambda k: (arrival[k], list(out).index(records[k][0]), k))
        for k in order:
            stream, r = records[k]
            out[stream].append(dataclasses.replace(r, seq=seq) if stream == "transitions" else (*r, seq))
            seq += 1
    return out


def check_recording(records, **kwargs):
    return check_contacts(records["phases"], records["contacts"], records["wrenches"], records["transitions"],
                          contact_limit_n=LIMIT_N, push_limit_n=PUSH_LIMIT_N, **kwargs)


def numbered_transitions(stream, first):
    """Tell the primitives' Transitions apart: the i-th says max_force first + i."""
    stream.transitions = [dataclasses.replace(r, max_force_n=first + i) for i, r in enumerate(stream.transitions)]
    return stream


def test_runs_that_restart_the_clock_are_checked_run_by_run():
    # An in-process evaluation starts the clock again at every run: the second run's stamps lie
    # over the first's. Ordered by stamp the two would interleave; by recording order they do not.
    first, second = Stream(), Stream()
    first.grasp()
    first.push()
    second.grasp(neighbour_samples=3)
    second.push(over_samples=4)
    numbered_transitions(first, 1.0)
    numbered_transitions(second, 3.0)
    assert second.phases[0][0] == first.phases[0][0] == 0.0
    records = in_recording_order(first, second)
    report = check_recording(records)
    assert report.segments == 2 and report.to_dict()["segments"] == 2
    assert [(p.index, p.segment, p.primitive, p.outcome) for p in report.primitives] == [
        (0, 0, "grasp", "done"), (1, 0, "push", "done"), (2, 1, "grasp", "done"), (3, 1, "push", "done")]
    assert report.unsampled == [] and [p.transition_max_force_n for p in report.primitives] == [1.0, 2.0, 3.0, 4.0]
    assert [p.targets for p in report.primitives] == [("object_1",), (), ("object_1",), ()]
    assert [(v.primitive_index, v.segment, v.kind, v.body) for v in report.violations] == [
        (2, 1, "neighbour", "object_2"), (3, 1, "push_force", "")]
    # Each segment is checked as that run alone, with its stamps.
    alone = second.check()
    assert [dataclasses.replace(v, primitive_index=v.primitive_index - 2, segment=0) for v in report.violations] == \
        alone.violations
    assert [p.samples for p in report.primitives] == [p.samples for p in first.check().primitives + alone.primitives]
    # seq, not the order of the lists, is the recording order.
    shuffled = {name: list(reversed(rows)) for name, rows in records.items()}
    assert check_recording(shuffled).to_dict() == report.to_dict()


def test_a_restart_that_does_not_go_back_needs_no_split():
    # A run that starts later than the last one ended shares no stamps with it: one clock will do.
    first, second = Stream(), Stream()
    first.grasp()
    second.t = first.t + 1.0
    second.grasp(neighbour_samples=3)
    report = check_recording(in_recording_order(first, second))
    assert report.segments == 1 and report.unsampled == []
    assert [(v.primitive_index, v.segment, v.body) for v in report.violations] == [(1, 0, "object_2")]


def test_a_graph_recording_whose_topics_arrive_late_is_one_clock():
    # A graph bag holds the topics in the order the recorder received them: contacts and wrenches
    # lag the phases, a Transition comes well after its primitive. The phases never go back.
    s = Stream()
    s.grasp(neighbour_samples=3)
    s.push(over_samples=4)
    s.grasp(success=False)
    numbered_transitions(s, 1.0)
    records = in_recording_order(s, lag_s={"contacts": 0.04, "wrenches": 0.02, "transitions": 0.25})
    # Really out of stamp order: a contact recorded after a phase change that it came before.
    assert any(c[0] < p[0] and c[2] > p[3] for p in records["phases"] for c in records["contacts"])
    report = check_recording(records)
    assert report.segments == 1
    assert report.to_dict() == s.check().to_dict()
    assert [p.transition_max_force_n for p in report.primitives] == [1.0, 2.0, 3.0]


def test_records_with_and_without_seq_do_not_mix():
    s = Stream()
    s.grasp()
    records = in_recording_order(s)
    with pytest.raises(ValueError, match="no seq"):
        check_recording({**records, "contacts": s.contacts})
    with pytest.raises(ValueError, match="no seq"):
        check_recording({**records, "phases": records["phases"][:-1] + s.phases[-1:]})
