"""sim_node's stand-in for the UR driver's tool_contact_controller: the action
``/tool_contact_controller/detect_tool_contact`` (ur_msgs/action/ToolContact).

While a goal runs, the robot controller, not the PC, watches for contact every control cycle and
stops the arm on it. That is why the executor asks for it on every grasp descent: its own force
guard reads the wrench over DDS on the PC, and on a loaded machine it can react many control cycles
late, pressing on whatever a finger landed on meanwhile (a CI run saw 191 N held, and neighbours
shoved 2 cm). The controller's stop does not depend on the PC's load.

The real controller detects contact from the joint currents; the stand-in reads the simulated
contact force instead and trips when the mean |F| of the last ``window`` control cycles (cycles
before the goal count as 0, as in the executor's guard) passes ``force_n``. Both then drop the
running trajectory and step back to where the tool was before the contact began, as URScript's
tool_contact does: here the joints ``STEP_BACK_CYCLES`` free cycles before it (holding where it
tripped kept the fingers pressed into the table with 161 N in a test, and stepping back one
cycle still left 150 N). The executor's guard sees the same samples and the goal's result, and reports a contact stop.
The goal succeeds (result SUCCESS) on contact, is cancelled on the client's cancel
(CANCELLED_BY_USER), and aborts (ABORTED_BY_CONTROLLER) when the robot program stops or a new goal
takes its place: one goal at a time.

Threads: the goal, cancel and execute callbacks run on a helper node of their own (the execute
callback waits for the goal's end); only sim_node's main thread touches the cell, in ``update``.
"""
from __future__ import annotations

import collections
import threading

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from ur_msgs.action import ToolContact
from vpg_perception.ros_helper_node import HelperNode
from vpg_perception.ros_names import in_cell

CONTROLLER_NODE = "tool_contact_controller"
ACTION_NAME = f"/{CONTROLLER_NODE}/detect_tool_contact"
# Below this |F| (N) a control cycle counts as free of contact (the executor's FREE_FORCE_N).
FREE_FORCE_N = 0.5
# How far back the step goes, in control cycles free of contact (8 ms each at 125 Hz: 2 mm at the
# guarded 5 cm/s), and how long it takes (s).
STEP_BACK_CYCLES = 5
STEP_BACK_S = 0.05


class ContactDetector:
    """The controller's contact test, without ROS: ``update(force_n)`` once per control cycle."""

    def __init__(self, force_n: float, window: int = 3):
        if not force_n > 0:
            raise ValueError(f"tool_contact_force_n must be > 0 N, got {force_n!r}")
        if window < 1:
            raise ValueError(f"tool contact window must be >= 1 control cycle, got {window}")
        self.force_n = float(force_n)
        self._recent: collections.deque = collections.deque(maxlen=int(window))

    def restart(self) -> None:
        self._recent.clear()

    def update(self, force_n: float) -> bool:
        """True when this cycle's force makes the filtered |F| pass the limit."""
        self._recent.append(float(force_n))
        return sum(self._recent) / self._recent.maxlen > self.force_n


class _Goal:
    def __init__(self, handle):
        self.handle = handle
        self.done = threading.Event()
        self.result = ToolContact.Result.SUCCESS


class ToolContactStandIn:
    """The action server on ``cell`` (a SimCell), gated by ``standin`` (UrDriverStandIn): goals are
    accepted only while the robot program runs."""

    def __init__(self, context, cell, standin, force_n: float, logger, window: int = 3):
        self._cell, self._standin, self._log = cell, standin, logger
        self._detector = ContactDetector(force_n, window)
        self._lock = threading.Lock()
        self._active: _Goal | None = None
        self._stopping = threading.Event()
        # Main thread only: the joints of the latest control cycles free of contact.
        self._free_q: collections.deque = collections.deque(maxlen=STEP_BACK_CYCLES)
        self._helper = HelperNode(CONTROLLER_NODE, context, threads=3)
        self._server = ActionServer(self._helper.node, ToolContact, in_cell(ACTION_NAME), self._execute,
                                    goal_callback=self._goal_callback, cancel_callback=lambda handle: CancelResponse.ACCEPT,
                                    callback_group=ReentrantCallbackGroup())
        self._helper.start()

    @property
    def force_n(self) -> float:
        return self._detector.force_n

    def close(self) -> None:
        """End a waiting goal (aborted), stop the threads, destroy the node (before the context goes)."""
        self._stopping.set()
        self._helper.stop()
        self._server.destroy()
        self._helper.close()

    # --- helper node threads -----------------------------------------------------------------
    def _goal_callback(self, request) -> GoalResponse:
        if not self._standin.trajectory_allowed():
            self._log.error("tool contact goal rejected: the robot program is not running")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _execute(self, handle):
        goal = _Goal(handle)
        with self._lock:
            # One goal at a time: a new one ends the one before (a client that lost its goal's
            # answer must not leave a stop armed for the motions after).
            previous, self._active = self._active, goal
            self._detector.restart()
            self._free_q.clear()
        if previous is not None:
            previous.result = ToolContact.Result.ABORTED_BY_CONTROLLER
            previous.done.set()
        while not goal.done.wait(0.02):
            if self._stopping.is_set():
                goal.result = ToolContact.Result.ABORTED_BY_CONTROLLER
                break
            if handle.is_cancel_requested:
                goal.result = ToolContact.Result.CANCELLED_BY_USER
                break
        with self._lock:
            if self._active is goal:
                self._active = None
        if goal.result == ToolContact.Result.SUCCESS:
            handle.succeed()
        elif goal.result == ToolContact.Result.CANCELLED_BY_USER:
            handle.canceled()
        else:
            handle.abort()
        return ToolContact.Result(result=goal.result)

    # --- main thread -------------------------------------------------------------------------
    def _step_back(self) -> None:
        if not self._free_q:
            # In contact since the goal began: nowhere known to be free, so it holds.
            self._cell.stop_trajectory()
            return
        self._cell.start_trajectory([STEP_BACK_S], self._free_q[0][None, :])
        self._free_q.clear()

    @property
    def watching(self) -> bool:
        with self._lock:
            return self._active is not None

    def update(self, force_n: float) -> None:
        """One control cycle's contact |F| (N): on contact the arm stops and holds, and the goal
        succeeds; a stopped program aborts the goal."""
        with self._lock:
            goal = self._active
            if goal is None or goal.done.is_set():
                return
            if not self._standin.trajectory_allowed():
                goal.result = ToolContact.Result.ABORTED_BY_CONTROLLER
            elif self._detector.update(force_n):
                self._step_back()
                goal.result = ToolContact.Result.SUCCESS
                self._log.debug(f"tool contact: {force_n:.1f} N; the arm stepped back to where it was free")
            else:
                if force_n < FREE_FORCE_N:
                    self._free_q.append(self._cell.joint_positions())
                return
            self._active = None
        goal.done.set()
