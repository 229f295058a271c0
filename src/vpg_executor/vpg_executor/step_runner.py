"""The ROS side of one VPG step (used by executor_node): converts the goal to a
``step.PrimitiveRequest`` and checks it (``step.validate_request``: a bad goal is refused before
anything waits, moves or is recorded), waits for the heightmap before, runs ``step.execute_step``
(the executor's rules, shared with the in-process cell), waits for the heightmap after (the first
whose source stamp is later than the end of the motion, arm at home) and publishes the
Transition (with the primitive's largest flange force and whether contact stopped it); plus the
autonomous loop. Every phase the primitive enters goes out on /vpg/executor_phase (goals and
autonomous steps alike), then "done" or "failed" when the step ends. ``stopping`` (set when the
node shuts down) ends every wait and motion at once. Not a Node: it is handed the node's entities so the node file stays thin."""
from __future__ import annotations

import collections
import dataclasses
import threading
import time

from builtin_interfaces.msg import Time
from vpg_interfaces.action import ExecutePrimitive
from vpg_interfaces.msg import Action, PrimitivePhase, Transition
from vpg_interfaces.srv import SelectAction

from vpg_perception.cell_config import CellConfig
from vpg_perception.ros_conversions import msg_to_heightmap, stamp_to_ns
from vpg_perception.task import Primitive

from .config import ExecutorConfig
from .motion import Arm, Cancelled
from .step import InvalidRequest, PrimitiveRequest, StepResult, execute_step, validate_request

SHUTTING_DOWN = "executor_node is shutting down"
PHASE_TOPIC = "/vpg/executor_phase"
# How long a step waits for the heightmap its action was chosen on when the policy had a newer one
# than this node yet (wall s): the same heightmap_node sends both, this copy is on its way.
DECISION_HEIGHTMAP_WAIT_S = 1.0
# At shutdown, how long the node keeps spinning after the running goal ended (its result must go out).
RESULT_GRACE_S = 0.3


# Heightmaps kept by stamp (3.2 s of a 10 Hz camera): the one an action was chosen on is among
# them when its goal arrives, a few hundred milliseconds after the decision.
RECENT_HEIGHTMAPS = 32


@dataclasses.dataclass
class GoalOutcome:
    """What the action server answers: ``success`` False with ``message`` when the primitive was
    refused or failed, or no heightmap came before it."""

    success: bool
    message: str
    grasp_success: bool = False
    gripper_width_m: float = 0.0
    change_detected: bool = False
    reward: float = 0.0
    cancelled: bool = False
    # Largest filtered flange force of the primitive (N; also when it failed), and whether a
    # guarded motion stopped on contact.
    max_force_n: float = 0.0
    contact_stop: bool = False

    @classmethod
    def of(cls, result: StepResult, note: str = "") -> "GoalOutcome":
        return cls(result.ok, result.message + note, result.grasp_success, result.gripper_width_m,
                   result.change_detected, result.reward, result.cancelled, result.max_force_n, result.contact_stop)


def request_of(action: Action) -> PrimitiveRequest:
    """The library form of an Action message, whatever it holds (``validate_request`` judges it);
    a pose with x and y both 0 means the cell centre."""
    p, o = action.pose.pose.position, action.pose.pose.orientation
    xy = None if abs(p.x) + abs(p.y) < 1e-9 else (float(p.x), float(p.y))
    try:
        primitive = Primitive.parse(action.primitive)
    except ValueError:
        primitive = int(action.primitive)
    return PrimitiveRequest(primitive, int(action.pixel_row), int(action.pixel_col), int(action.rotation_index),
                            float(action.angle), float(action.grasp_depth), xy, str(action.pose.header.frame_id),
                            float(p.z), (float(o.x), float(o.y), float(o.z), float(o.w)))


def _time_msg(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


class StepRunner:
    """``phase_pub``: a PrimitivePhase publisher (``PHASE_TOPIC``), or None for none."""

    def __init__(self, node, backend, cell: CellConfig, config: ExecutorConfig, transition_pub, recording,
                 heightmap_timeout_s: float, phase_pub=None):
        self.node = node
        self.phase_pub = phase_pub
        self.backend = backend
        self.cell = cell
        self.config = config
        self.transition_pub = transition_pub
        self.recording = recording
        self.heightmap_timeout_s = heightmap_timeout_s
        self.busy = threading.Lock()
        self._heightmap_cv = threading.Condition()
        self._recent: "collections.OrderedDict[int, object]" = collections.OrderedDict()
        self.stopping = threading.Event()
        self.log = node.get_logger()
        # For /diagnostics: steps run, steps that failed, the last outcome's message.
        self.steps, self.failures, self.last_message, self.last_ok = 0, 0, "idle", True

    def heightmap_callback(self, msg) -> None:
        with self._heightmap_cv:
            stamp = stamp_to_ns(msg.header.stamp)
            self._recent.pop(stamp, None)  # the last one received is the latest, whatever its stamp
            self._recent[stamp] = msg
            while len(self._recent) > RECENT_HEIGHTMAPS:
                self._recent.popitem(last=False)
            self._heightmap_cv.notify_all()

    def heightmap_before(self, action: Action):
        """The heightmap ``action`` was chosen on when it is here (so the step is scored, and learnt
        from, on what the policy saw; it is waited for a moment when newer than any here yet: the
        policy got it first), else the latest one (waiting for one if none came yet)."""
        chosen_on = stamp_to_ns(action.heightmap_stamp)
        deadline = time.monotonic() + DECISION_HEIGHTMAP_WAIT_S
        with self._heightmap_cv:
            while chosen_on > 0 and chosen_on not in self._recent:
                newest = stamp_to_ns(self._latest().header.stamp) if self._recent else -1
                remaining = deadline - time.monotonic()
                if newest >= chosen_on or remaining <= 0 or self.stopping.is_set():
                    break  # gone past it, or it is not coming: the latest instead
                self._heightmap_cv.wait(timeout=min(remaining, 0.05))
            found = self._recent.get(chosen_on) if chosen_on > 0 else None
        return found if found is not None else self.wait_heightmap(-1, self.heightmap_timeout_s)

    def wait_heightmap(self, newer_than_ns: int, timeout_s: float):
        """The latest heightmap with a source stamp > ``newer_than_ns``, or None after ``timeout_s``
        or once ``stopping`` is set."""
        deadline = time.monotonic() + timeout_s
        with self._heightmap_cv:
            while not self._recent or stamp_to_ns(self._latest().header.stamp) <= newer_than_ns:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self.stopping.is_set():
                    return None
                self._heightmap_cv.wait(timeout=min(remaining, 0.1))
            return self._latest()

    def _latest(self):
        return next(reversed(self._recent.values()))

    def stop(self, spin_once, timeout_s: float) -> bool:
        """Stop whatever runs (a goal or an autonomous step: the arm brakes where it is, no
        recovery) and wait, calling ``spin_once()`` so that the goal's result still goes out, until
        it has ended; False (logged) when it had not after ``timeout_s``."""
        self.stopping.set()
        if not self.busy.locked():
            return True
        self.log.info(f"{SHUTTING_DOWN}: stopping the running primitive")
        deadline = time.monotonic() + timeout_s
        while self.busy.locked() and time.monotonic() < deadline:
            spin_once()
        if self.busy.locked():
            self.log.error(f"the running primitive did not stop within {timeout_s} s")
            return False
        # The ended goal's result goes out from the node's executor, as a task queued behind the
        # sensor callbacks (the wrench alone comes at 125 Hz), and must reach the client before
        # the process exits: a short spell of spinning, not a count of spins.
        until = time.monotonic() + RESULT_GRACE_S
        while time.monotonic() < until:
            spin_once()
        return True

    def publish_phase(self, action: Action, phase: str) -> None:
        if self.phase_pub is None:
            return
        msg = PrimitivePhase(primitive=action.primitive, phase=phase)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = self.cell.robot_frame
        self.phase_pub.publish(msg)

    def run_step(self, action: Action, on_phase, should_stop) -> GoalOutcome:
        def phase(name: str) -> None:
            self.publish_phase(action, name)
            on_phase(name)

        outcome = self._run_step(action, phase, should_stop)
        self.publish_phase(action, "done" if outcome.success else "failed")
        self.steps += 1
        self.failures += 0 if outcome.success else 1
        self.last_message, self.last_ok = outcome.message, outcome.success
        return outcome

    def _run_step(self, action: Action, on_phase, should_stop) -> GoalOutcome:
        request = request_of(action)
        try:
            validate_request(request, self.cell, self.config)
        except InvalidRequest as error:
            self.log.warning(f"refused /vpg/execute goal: {error}")
            return GoalOutcome(False, f"refused: {error}")
        before_msg = self.heightmap_before(action)
        if before_msg is None:
            if self.stopping.is_set():
                return GoalOutcome(False, f"{SHUTTING_DOWN}; nothing was done", cancelled=True)
            return GoalOutcome(False, f"no /vpg/heightmap within {self.heightmap_timeout_s} s; is heightmap_node running?")
        before = msg_to_heightmap(before_msg)
        if self.recording is not None:
            self.recording.write_action(action)
        arm = Arm(self.backend, self.cell, self.config, on_phase=on_phase,
                  should_stop=lambda: self.stopping.is_set() or should_stop())
        after_msgs = []

        def observe_after():
            end_ns = self.node.get_clock().now().nanoseconds
            on_phase("observe")
            msg = self.wait_heightmap(max(end_ns, stamp_to_ns(before_msg.header.stamp)), self.heightmap_timeout_s)
            if msg is None and self.stopping.is_set():
                raise Cancelled(f"{SHUTTING_DOWN} (no heightmap after the motion awaited)")
            after_msgs.append(msg)
            return msg_to_heightmap(msg) if msg is not None else None

        result = execute_step(arm, self.cell, self.config, request, before, observe_after,
                              recovery_should_stop=self.stopping.is_set)
        if not result.ok:
            if self.stopping.is_set():
                outcome = GoalOutcome.of(result)
                outcome.message = f"{SHUTTING_DOWN}: {outcome.message}"
                return outcome
            if not result.cancelled:
                self.log.warning(result.message)
            return GoalOutcome.of(result)
        after_msg = after_msgs[0]
        msg = Transition(action=action, reward=result.reward, grasp_success=result.grasp_success,
                         change_detected=result.change_detected, gripper_width=result.gripper_width_m,
                         max_force=result.max_force_n, contact_stop=result.contact_stop,
                         heightmap_before_stamp=before_msg.header.stamp,
                         heightmap_after_stamp=after_msg.header.stamp if after_msg is not None else _time_msg(0))
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = self.cell.robot_frame
        self.transition_pub.publish(msg)
        note = "" if after_msg is not None else f"; no heightmap after the motion within {self.heightmap_timeout_s} s"
        self.log.info(f"{result.request.primitive.label}: reward {result.reward}, grasp {result.grasp_success}, "
                      f"{result.score.changed_cells} cells changed, largest force {result.max_force_n:.1f} N"
                      + (", stopped on contact" if result.contact_stop else "") + note)
        return GoalOutcome.of(result, note)

    def execute_goal(self, goal_handle):
        result = ExecutePrimitive.Result()
        if not self.busy.acquire(blocking=False):
            result.message = "another primitive is running"
            goal_handle.abort()
            return result

        def on_phase(phase: str) -> None:
            goal_handle.publish_feedback(ExecutePrimitive.Feedback(phase=phase))

        try:
            try:
                outcome = self.run_step(goal_handle.request.action, on_phase, lambda: goal_handle.is_cancel_requested)
            except Exception as error:  # the server must answer every goal, whatever broke
                self.log.error(f"primitive crashed: {error!r}")
                outcome = GoalOutcome(False, f"internal error: {error!r}")
            result.success, result.message = outcome.success, outcome.message
            result.grasp_success, result.gripper_width = outcome.grasp_success, outcome.gripper_width_m
            result.change_detected, result.reward = outcome.change_detected, outcome.reward
            result.max_force, result.contact_stop = outcome.max_force_n, outcome.contact_stop
            if outcome.cancelled and goal_handle.is_cancel_requested:
                goal_handle.canceled()
            elif outcome.success:
                on_phase("done")
                goal_handle.succeed()
            else:
                goal_handle.abort()
            return result
        finally:
            # Only now: ``stop`` waits on it, and the goal's state must be set by then.
            self.busy.release()

    def autonomous_loop(self, client, stop_event: threading.Event, explore: bool, max_actions: int,
                        policy_timeout_s: float) -> None:
        """Heightmap -> /vpg/select_action -> execute -> Transition, until stopped; every failure is
        logged and the loop goes on, except that it waits while an operator is needed."""
        done = 0
        while not stop_event.is_set() and (max_actions <= 0 or done < max_actions):
            try:
                needed = self.backend.operator_needed()
                if needed is not None:
                    # No decision is asked for, so none waits to be sent when the robot comes back.
                    self.log.warning(f"autonomous loop waiting for an operator ({needed}); call /vpg/rearm once "
                                     "the cell is safe", throttle_duration_sec=10.0)
                    stop_event.wait(0.5)
                    continue
                if not client.wait_for_service(timeout_sec=1.0):
                    self.log.warning("waiting for /vpg/select_action (policy_node not running?)",
                                     throttle_duration_sec=10.0)
                    continue
                if self.wait_heightmap(-1, 1.0) is None:
                    self.log.warning("waiting for /vpg/heightmap", throttle_duration_sec=10.0)
                    continue
                future = client.call_async(SelectAction.Request(explore=explore))
                deadline = time.monotonic() + policy_timeout_s
                while not future.done() and time.monotonic() < deadline and not stop_event.is_set():
                    time.sleep(0.01)
                if not future.done():
                    future.cancel()
                    self.log.warning(f"/vpg/select_action gave no answer within {policy_timeout_s} s; retrying")
                    continue
                answer = future.result()
                if not answer.success:
                    self.log.warning(f"policy declined: {answer.message}", throttle_duration_sec=5.0)
                    stop_event.wait(0.5)
                    continue
                with self.busy:
                    outcome = self.run_step(answer.action, lambda phase: None, stop_event.is_set)
                done += 1
                if not outcome.success:
                    self.log.warning(f"step {done}: {outcome.message}")
            except Exception as error:  # never let the loop die
                self.log.error(f"autonomous step failed: {error!r}; going on")
                stop_event.wait(1.0)
        self.log.info(f"autonomous loop ended after {done} actions")


__all__ = ["StepRunner", "GoalOutcome", "request_of"]
