"""Did a recorded run collide? Recomputed from the streams a bag holds, with no rclpy.

Issue 14's rule: no grasp touches a neighbour past ``contact_force_limit_n`` before its jaws
close, and no push presses past ``push_force_limit_n``, each for more than one control period.
The inputs are plain records (tuples, or the NamedTuples below; the bag reader in ``bag_cli``
and ``vpg_bringup.inprocess.trace`` make them), times in seconds of simulated time (header stamps):

- phases: ``(t_s, primitive, phase)`` as /vpg/executor_phase (primitive: 0 push, 1 grasp);
- contacts: ``(t_s, [(body, robot_link, normal_force_n), ...])`` as /sim/contacts, one record
  per control period holding every robot link / body pair in contact (a pair absent is 0 N);
- wrenches: ``(t_s, fx, fy, fz, tx, ty, tz)`` as /force_torque_sensor_broadcaster/wrench;
- transitions: ``TransitionRecord`` or ``(t_s, primitive, grasp_success[, max_force, contact_stop])``.

Each record may end in ``seq``: its place in the recording (the message's position in the bag,
in every stream alike). Give it for a recording whose clock restarts: an in-process evaluation
starts simulated time again at every run, so one bag holds several runs over the same stamps.

How it splits a recording at clock resets (only when the records carry ``seq``):

- The phases, in recording order, are the skeleton: a clock segment ends where a phase stamp is
  earlier than the one before it. One publisher stamps them, so in a graph bag (one clock) they
  never go back, however the recorder interleaved the topics. Every primitive has phase records
  at its first and last sample, so a segment's phases span all its samples.
- Every other record belongs to the segment whose first phase comes last before it in the
  recording (in-process the recorder writes each run whole, in time order, phases first).
- Each segment is checked on its own, by stamp, as one clock. A restart that does not show as a
  phase stamp going back starts no new segment, and needs none: its run then lies wholly after
  the one before it in time, so ordering by stamp keeps them apart.
- Without ``seq`` the records are taken as one clock, ordered by stamp.

How it decides:

- A primitive spans its first phase to its "done"/"failed". One with no end (the bag cut, or the
  executor restarted: another kind or its first phase again follows) is "incomplete", checked up
  to where the next one starts or the bag ends. A sample stamped exactly at a phase change
  counts to the phase before: it shows the state that phase ended in (in-process, no time
  passes between the end of one motion and the next phase).
- Grasps: the phases before the jaws close (approach, open, descend) may touch nothing but the
  target. The force on an object is the sum over the robot links touching it; "table" and
  "floor" are not objects. The target is an object that both fingers touch in one sample of the
  "lift", and only a successful grasp (its Transition, else the "drop" phase) has one.
  A failed grasp has no target: the bag cannot tell a finger pressed on the target's top from
  one pressed on a neighbour, so any object above the limit counts (kind "untargeted"). The
  check may thus over-report a failed grasp, never miss a neighbour.
- Pushes: |F| of the wrench during "descend" and "push" against the push limit.
- A run is the consecutive samples of one object (or of the wrench) above the limit within the
  checked phases of one primitive; its duration is last minus first stamp. It is a violation
  when that exceeds ``period_s`` by more than ``tolerance_s``: the sim clock moves in physics
  steps (1/240 s), so 125 Hz samples lie 8.3 ms apart, and "more than one period" must not flag
  two samples. Default tolerance: a quarter period.
"""
from __future__ import annotations

import bisect
import dataclasses
import math
from typing import Iterable, NamedTuple, Sequence

CONTROL_PERIOD_S = 1.0 / 125.0  # the UR driver's wrench rate, sim_node's wrench_rate_hz default
DEFAULT_CONTACT_LIMIT_N = 5.0
DEFAULT_PUSH_LIMIT_N = 60.0
PUSH, GRASP = 0, 1
PRIMITIVE_NAMES = {PUSH: "push", GRASP: "grasp"}
GROUND_BODIES = frozenset({"table", "floor"})
FINGER_LINKS = ("finger_left", "finger_right")
# The phases before the jaws close: "The fingers may touch nothing but the target before they close."
GRASP_CHECKED_PHASES = frozenset({"approach", "open", "descend"})
PUSH_CHECKED_PHASES = frozenset({"descend", "push"})
END_PHASES = frozenset({"done", "failed"})

__all__ = ["CONTROL_PERIOD_S", "ContactPair", "ContactRecord", "ContactReport", "PhaseRecord", "PrimitiveCheck",
           "TransitionRecord", "Violation", "WrenchRecord", "check_contacts"]


# Named forms of the plain tuples the check takes (any tuple of the same layout will do).
class PhaseRecord(NamedTuple):
    t_s: float
    primitive: int
    phase: str
    seq: int | None = None


class ContactPair(NamedTuple):
    body: str
    robot_link: str
    normal_force_n: float


class ContactRecord(NamedTuple):
    t_s: float
    pairs: list[ContactPair]
    seq: int | None = None


class WrenchRecord(NamedTuple):
    """Force N and torque N m at the flange, tool0 axes."""

    t_s: float
    fx: float
    fy: float
    fz: float
    tx: float
    ty: float
    tz: float
    seq: int | None = None


@dataclasses.dataclass(frozen=True)
class TransitionRecord:
    """What a /vpg/transitions message says about the primitive before it (stamp: heightmap after)."""

    t_s: float
    primitive: int
    grasp_success: bool
    max_force_n: float = 0.0
    contact_stop: bool = False
    seq: int | None = None


@dataclasses.dataclass(frozen=True)
class Violation:
    """A run past the limit for more than one control period.

    kind: "neighbour" (a successful grasp pressed another object than its target), "untargeted"
    (a grasp with no target pressed an object), "push_force" (|F| of a push); body: the object
    ("" for a push); links: robot links that touched it; phase: where the run began; segment:
    the clock segment (0, 1, ... at each clock reset) whose stamps time_s is in."""

    time_s: float
    primitive_index: int
    primitive: str
    kind: str
    body: str
    links: tuple[str, ...]
    phase: str
    peak_force_n: float
    duration_s: float
    samples: int
    segment: int = 0


@dataclasses.dataclass
class PrimitiveCheck:
    """One primitive as the check saw it. outcome: "done", "failed" or "incomplete" (bag cut);
    grasp_success None for pushes; samples: contact (grasp) or wrench (push) samples checked;
    transition_* None when no Transition matched it (a failed primitive has none in a graph run);
    segment: its clock segment (start_s and end_s are stamps of that clock)."""

    index: int
    primitive: str
    start_s: float
    end_s: float
    outcome: str
    grasp_success: bool | None
    targets: tuple[str, ...]
    samples: int
    max_object_force_n: float = 0.0
    max_target_force_n: float = 0.0
    max_push_force_n: float = 0.0
    transition_max_force_n: float | None = None
    contact_stop: bool | None = None
    segment: int = 0


@dataclasses.dataclass
class ContactReport:
    contact_limit_n: float
    push_limit_n: float
    period_s: float
    tolerance_s: float
    primitives: list[PrimitiveCheck]
    violations: list[Violation]
    segments: int = 1
    """Clock segments: 1 plus the clock resets found (see the module docstring)."""

    @property
    def ok(self) -> bool:
        return not self.violations

    @property
    def grasps_checked(self) -> int:
        return sum(1 for p in self.primitives if p.primitive == "grasp")

    @property
    def pushes_checked(self) -> int:
        return sum(1 for p in self.primitives if p.primitive == "push")

    @property
    def unsampled(self) -> list[int]:
        """Primitives with no sample in their checked phases: the check saw nothing of them
        (a motion refused before it moved has none; a gap in the recording also shows here)."""
        return [p.index for p in self.primitives if p.samples == 0]

    @property
    def max_neighbour_force_n(self) -> float:
        """Largest force on an object other than the target before the jaws closed, any duration."""
        return max([p.max_object_force_n for p in self.primitives if p.primitive == "grasp"] + [0.0])

    @property
    def max_target_force_n(self) -> float:
        return max([p.max_target_force_n for p in self.primitives] + [0.0])

    @property
    def max_push_force_n(self) -> float:
        return max([p.max_push_force_n for p in self.primitives] + [0.0])

    def to_dict(self) -> dict:
        return {
            "ok": self.ok,
            "contact_limit_n": self.contact_limit_n,
            "push_limit_n": self.push_limit_n,
            "period_s": self.period_s,
            "tolerance_s": self.tolerance_s,
            "segments": self.segments,
            "grasps_checked": self.grasps_checked,
            "pushes_checked": self.pushes_checked,
            "incomplete": sum(1 for p in self.primitives if p.outcome == "incomplete"),
            "unsampled": self.unsampled,
            "max_neighbour_force_n": self.max_neighbour_force_n,
            "max_target_force_n": self.max_target_force_n,
            "max_push_force_n": self.max_push_force_n,
            "violations": [dataclasses.asdict(v) for v in self.violations],
            # end_s is None for a primitive the bag cut off (JSON has no infinity).
            "primitives": [{**dataclasses.asdict(p), "end_s": p.end_s if math.isfinite(p.end_s) else None}
                           for p in self.primitives],
        }


@dataclasses.dataclass
class _Span:
    index: int
    primitive: int
    start_s: float
    end_s: float
    outcome: str
    phases: list[tuple[float, str]]


def _spans(phases: Sequence[tuple[float, int, str]]) -> list[_Span]:
    """Primitives from one clock's phase stream, in order of time (equal stamps in recording order)."""
    spans: list[_Span] = []
    current: _Span | None = None
    for t, primitive, phase in phases:
        if phase in END_PHASES:
            if current is not None:
                current.end_s, current.outcome = t, phase
                spans.append(current)
                current = None
            continue
        if current is not None and (primitive != current.primitive or phase == current.phases[0][1]):
            # A new primitive (another kind, or its first phase again) without an end to the last
            # one: the executor restarted mid-primitive.
            current.end_s = t
            spans.append(current)
            current = None
        if current is None:
            current = _Span(len(spans), primitive, t, math.inf, "incomplete", [])
        current.phases.append((t, phase))
    if current is not None:
        spans.append(current)
    for i, span in enumerate(spans):
        span.index = i
    return spans


def _seq(record, length: int) -> int | None:
    """The trailing ``seq`` of a record with ``length`` fields before it, None where it has none."""
    return record[length] if len(record) > length and record[length] is not None else None


def _segment_starts(phases: list[tuple[float, int, str, int | None]]) -> list[int] | None:
    """The ``seq`` of each clock segment's first phase, or None for records without ``seq`` (one clock)."""
    with_seq = sum(1 for r in phases if r[3] is not None)
    if with_seq == 0:
        return None
    if with_seq != len(phases):
        raise ValueError(f"{len(phases) - with_seq} of {len(phases)} phase records have no seq: give every record "
                         "its place in the recording, or none")
    ordered = sorted(phases, key=lambda r: r[3])
    starts = [ordered[0][3]]
    for previous, record in zip(ordered, ordered[1:]):
        if record[0] < previous[0]:  # the clock went back: a new run
            starts.append(record[3])
    return starts


def _split(rows: list, starts: list[int] | None, segments: int, what: str) -> list[list]:
    """``rows`` ((t, ..., seq)) per clock segment, each ordered by (t, seq)."""
    parts: list[list] = [[] for _ in range(segments)]
    if starts is None:
        parts[0] = sorted(rows, key=lambda r: r[0])  # stable: equal stamps keep the given order
        return parts
    missing = sum(1 for r in rows if r[-1] is None)
    if missing:
        raise ValueError(f"{missing} of {len(rows)} {what} records have no seq while the phases have: give every "
                         "record its place in the recording, or none")
    for row in rows:
        parts[max(bisect.bisect_right(starts, row[-1]) - 1, 0)].append(row)
    for part in parts:
        part.sort(key=lambda r: (r[0], r[-1]))
    return parts


def _phase_at(span: _Span, starts: list[float], t: float) -> str:
    """The phase of a sample at ``t`` (start_s < t <= end_s); a tie goes to the phase before."""
    return span.phases[max(bisect.bisect_left(starts, t) - 1, 0)][1]


def _in_span(times: list[float], span: _Span) -> range:
    """Indices of the samples inside the span: after its first phase, up to and with its end."""
    lo = bisect.bisect_right(times, span.start_s)
    hi = bisect.bisect_right(times, span.end_s) if math.isfinite(span.end_s) else len(times)
    return range(lo, hi)


class _Runs:
    """Runs above the limit per key; closes them into violations."""

    def __init__(self, limit: float, period_s: float, tolerance_s: float, span: _Span, kind: str, segment: int = 0):
        self.limit, self.period_s, self.tolerance_s = limit, period_s, tolerance_s
        self.span, self.kind, self.segment = span, kind, segment
        self.open: dict[str, list] = {}  # key -> [start_t, last_t, peak, samples, links, phase]
        self.violations: list[Violation] = []

    def update(self, t: float, phase: str, values: dict[str, tuple[float, set[str]]]) -> None:
        for key in [k for k in self.open if values.get(k, (0.0, set()))[0] <= self.limit]:
            self._close(key)
        for key, (force, links) in values.items():
            if force <= self.limit:
                continue
            run = self.open.get(key)
            if run is None:
                self.open[key] = [t, t, force, 1, set(links), phase]
            else:
                run[1], run[2], run[3] = t, max(run[2], force), run[3] + 1
                run[4] |= links

    def close_all(self) -> None:
        for key in list(self.open):
            self._close(key)

    def _close(self, key: str) -> None:
        start, last, peak, samples, links, phase = self.open.pop(key)
        duration = last - start
        if duration > self.period_s + self.tolerance_s:
            self.violations.append(Violation(start, self.span.index, PRIMITIVE_NAMES.get(self.span.primitive, "?"),
                                             self.kind, "" if self.kind == "push_force" else key,
                                             tuple(sorted(links)), phase,
                                             float(peak), float(duration), samples, self.segment))


def _as_transition(record) -> TransitionRecord:
    if isinstance(record, TransitionRecord):
        return record
    return TransitionRecord(*record)


def _match_transitions(spans: list[_Span], transitions: Sequence[TransitionRecord]) -> dict[int, TransitionRecord]:
    """Each Transition of one clock segment (in order of time) to the primitive that ended last by
    its stamp (a Transition is stamped with the heightmap after its primitive; the next primitive
    may start at that very stamp), when of the same kind; the first one wins."""
    matched: dict[int, TransitionRecord] = {}
    ends = [s.end_s for s in spans]  # in order: each primitive ends before the next starts
    for record in transitions:
        i = bisect.bisect_right(ends, record.t_s) - 1
        if i < 0 or i in matched:
            continue
        if spans[i].primitive == int(record.primitive):
            matched[i] = record
    return matched


def check_contacts(phases: Iterable[Sequence],
                   contacts: Iterable[Sequence],
                   wrenches: Iterable[Sequence[float]],
                   transitions: Iterable = (),
                   contact_limit_n: float = DEFAULT_CONTACT_LIMIT_N,
                   push_limit_n: float = DEFAULT_PUSH_LIMIT_N,
                   period_s: float = CONTROL_PERIOD_S,
                   tolerance_s: float | None = None) -> ContactReport:
    """The collision report of one recording (see the module docstring for the rules and for
    ``seq``, the records' place in the recording, which splits it at clock resets)."""
    if not (contact_limit_n > 0 and push_limit_n > 0 and period_s > 0):
        raise ValueError(f"limits and period must be positive, got contact {contact_limit_n} N, push "
                         f"{push_limit_n} N, period {period_s} s")
    tolerance_s = period_s / 4.0 if tolerance_s is None else float(tolerance_s)
    phase_rows = [(float(r[0]), int(r[1]), str(r[2]), _seq(r, 3)) for r in phases]
    contact_rows = [(float(r[0]), list(r[1]), _seq(r, 2)) for r in contacts]
    wrench_rows = [(float(w[0]), math.sqrt(float(w[1]) ** 2 + float(w[2]) ** 2 + float(w[3]) ** 2), _seq(w, 7))
                   for w in wrenches]
    transition_rows = [(record.t_s, record, record.seq) for record in map(_as_transition, transitions)]
    starts = _segment_starts(phase_rows)
    segments = 1 if starts is None else len(starts)
    parts = zip(_split(phase_rows, starts, segments, "phase"), _split(contact_rows, starts, segments, "contact"),
                _split(wrench_rows, starts, segments, "wrench"),
                _split(transition_rows, starts, segments, "transition"))
    checks: list[PrimitiveCheck] = []
    violations: list[Violation] = []
    for segment, (seg_phases, seg_contacts, seg_wrenches, seg_transitions) in enumerate(parts):
        spans = _spans([r[:3] for r in seg_phases])
        for span in spans:
            span.index += len(checks)
        _check_segment(segment, spans, seg_contacts, seg_wrenches, [r[1] for r in seg_transitions],
                       contact_limit_n, push_limit_n, period_s, tolerance_s, checks, violations)
    violations.sort(key=lambda v: (v.segment, v.time_s))
    return ContactReport(float(contact_limit_n), float(push_limit_n), float(period_s), tolerance_s, checks, violations,
                         segments)


def _check_segment(segment: int, spans: list[_Span], contact_rows: list, wrench_rows: list,
                   transitions: list[TransitionRecord], contact_limit_n: float, push_limit_n: float,
                   period_s: float, tolerance_s: float, checks: list[PrimitiveCheck],
                   violations: list[Violation]) -> None:
    """The primitives of one clock segment (records ordered by stamp) into ``checks`` and ``violations``."""
    contact_times = [r[0] for r in contact_rows]
    wrench_times = [r[0] for r in wrench_rows]
    first = spans[0].index if spans else 0
    matched = {first + i: record for i, record in _match_transitions(spans, transitions).items()}
    for span in spans:
        starts = [t for t, _ in span.phases]
        names = [p for _, p in span.phases]
        transition = matched.get(span.index)
        name = PRIMITIVE_NAMES.get(span.primitive, f"primitive_{span.primitive}")
        check = PrimitiveCheck(span.index, name, span.start_s, span.end_s, span.outcome, None, (), 0,
                               transition_max_force_n=None if transition is None else float(transition.max_force_n),
                               contact_stop=None if transition is None else bool(transition.contact_stop),
                               segment=segment)
        if span.primitive == GRASP:
            if transition is not None:
                check.grasp_success = bool(transition.grasp_success)
            else:
                check.grasp_success = span.outcome == "done" and "drop" in names
            samples = [(contact_rows[i][0], _phase_at(span, starts, contact_rows[i][0]), contact_rows[i][1])
                       for i in _in_span(contact_times, span)]
            targets: set[str] = set()
            if check.grasp_success:
                for _, phase, pairs in samples:
                    if phase == "lift":
                        links_of: dict[str, set[str]] = {}
                        for body, link, force in pairs:
                            if float(force) > 0.0 and body not in GROUND_BODIES:
                                links_of.setdefault(body, set()).add(link)
                        targets |= {b for b, links in links_of.items() if set(FINGER_LINKS) <= links}
            check.targets = tuple(sorted(targets))
            runs = _Runs(contact_limit_n, period_s, tolerance_s, span, "neighbour" if targets else "untargeted",
                         segment)
            for t, phase, pairs in samples:
                if phase not in GRASP_CHECKED_PHASES:
                    runs.close_all()
                    continue
                check.samples += 1
                per_body: dict[str, tuple[float, set[str]]] = {}
                for body, link, force in pairs:
                    if body in GROUND_BODIES:
                        continue
                    total, links = per_body.get(body, (0.0, set()))
                    per_body[body] = (total + float(force), links | {link})
                for body, (force, _) in per_body.items():
                    if body in targets:
                        check.max_target_force_n = max(check.max_target_force_n, force)
                    else:
                        check.max_object_force_n = max(check.max_object_force_n, force)
                runs.update(t, phase, {b: v for b, v in per_body.items() if b not in targets})
            runs.close_all()
            violations.extend(runs.violations)
        else:
            runs = _Runs(push_limit_n, period_s, tolerance_s, span, "push_force", segment)
            for i in _in_span(wrench_times, span):
                t, force = wrench_rows[i][:2]
                phase = _phase_at(span, starts, t)
                if phase not in PUSH_CHECKED_PHASES:
                    runs.close_all()
                    continue
                check.samples += 1
                check.max_push_force_n = max(check.max_push_force_n, force)
                runs.update(t, phase, {"wrench": (force, set())})
            runs.close_all()
            violations.extend(runs.violations)
        checks.append(check)
