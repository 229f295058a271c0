"""What the simulated robot felt during one in-process step: the in-process form of the graph's
/vpg/executor_phase, /sim/contacts and /force_torque_sensor_broadcaster/wrench streams.

``InProcessCell`` fills ``EpisodeStep.trace`` with one ``TraceSample`` per control period of
every motion, plus one at each phase change; ``InProcessRecorder`` writes them to a bag in the
graph's layout, so ``vpg bag contacts`` checks either alike, and ``check_trace`` checks a run
straight from its steps, without a bag.
"""
from __future__ import annotations

import dataclasses
from typing import Iterable, Sequence

import numpy as np

from vpg_sim_bridge.contacts import ContactSample

__all__ = ["TraceSample", "check_trace", "iter_phase_changes", "trace_records"]


@dataclasses.dataclass(eq=False)
class TraceSample:
    """time_ns: simulated time (the stamp the graph would give); primitive: Action.PUSH 0 /
    GRASP 1; phase: the executor's phase name (approach ... retreat, done, failed); wrench:
    (fx, fy, fz, tx, ty, tz) in N and N m at the flange, tool0 axes; contacts: ground truth."""

    time_ns: int
    primitive: int
    phase: str
    wrench: np.ndarray
    contacts: list[ContactSample] = dataclasses.field(default_factory=list)

    @property
    def force_n(self) -> float:
        return float(np.linalg.norm(np.asarray(self.wrench, dtype=float)[:3]))


def trace_records(steps: Iterable) -> tuple[list, list, list, list]:
    """(phases, contacts, wrenches, transitions) records of ``vpg_executor.contact_check`` from
    ``EpisodeStep``s, as the bag would give them: a phase record at each change, and a closing
    "done"/"failed" (by ``step.ok``) where the trace has none. Each record's ``seq`` is its place
    in the order ``InProcessRecorder`` writes the steps, so steps of several runs that each
    restart the clock (an evaluation) are checked run by run, as their bag is."""
    from vpg_executor.contact_check import ContactPair, ContactRecord, PhaseRecord, TransitionRecord, WrenchRecord
    phases, contacts, wrenches, transitions = [], [], [], []
    seq = 0
    for step in steps:
        trace: Sequence[TraceSample] = getattr(step, "trace", None) or []
        for sample, phase_change in iter_phase_changes(trace, bool(getattr(step, "ok", True))):
            t = sample.time_ns * 1e-9
            if phase_change is not None:
                phases.append(PhaseRecord(t, int(sample.primitive), phase_change, seq))
                seq += 1
            if phase_change is None or sample.phase == phase_change:
                contacts.append(ContactRecord(t, [ContactPair(c.body_name, c.robot_link, float(c.normal_force_n))
                                                  for c in sample.contacts], seq))
                wrenches.append(WrenchRecord(t, *(float(v) for v in np.asarray(sample.wrench, dtype=float)[:6]),
                                             seq=seq + 1))
                seq += 2
        after = getattr(step, "after", None)
        if trace and after is not None:
            score = getattr(step, "score", None)
            transitions.append(TransitionRecord(after.stamp_ns * 1e-9, int(trace[0].primitive),
                                                bool(step.grasp_success),
                                                float(getattr(score, "max_force_n", 0.0) or 0.0),
                                                bool(getattr(score, "contact_stop", False)), seq))
            seq += 1
    return phases, contacts, wrenches, transitions


def iter_phase_changes(trace: Sequence[TraceSample], ok: bool):
    """(sample, phase or None) for each sample of a step's trace: the phase name where it starts a
    new phase, else None; then, where the trace does not end in "done"/"failed", one closing
    entry (the last sample with that phase name; its contacts are not a new sample)."""
    previous = None
    for sample in trace:
        key = (int(sample.primitive), sample.phase)
        yield sample, (sample.phase if key != previous else None)
        previous = key
    if trace and trace[-1].phase not in ("done", "failed"):
        yield trace[-1], ("done" if ok else "failed")


def check_trace(steps: Iterable, **limits):
    """``contact_check.check_contacts`` over the traces of ``steps`` (keyword limits as there)."""
    from vpg_executor.contact_check import check_contacts
    phases, contacts, wrenches, transitions = trace_records(steps)
    return check_contacts(phases, contacts, wrenches, transitions, **limits)
