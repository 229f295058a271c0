"""The supervisor's view of a running graph: reset the cell, ask the policy, execute, observe.

Used by ``graph.backend`` (the graph's Cell and Agent). It only talks the docs/design.md interfaces,
so it drives the simulated and the real graph alike (the real one has no /sim/reset).
"""
from __future__ import annotations

import threading
import time

import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int64
from std_srvs.srv import Trigger
from vpg_interfaces.action import ExecutePrimitive
from vpg_interfaces.msg import SceneState
from vpg_interfaces.srv import ResetScene, SelectAction

from vpg_executor.robot_ready import REARM_SERVICE
from vpg_executor.ros_action_client import LockedActionClient
from vpg_perception import ur_driver_interface as ur
from vpg_perception.ros_names import cell_name, cell_namespace, in_cell
from vpg_perception.task import Primitive

from vpg_bringup.episode import EpisodeStep


def _primitive(action):
    """The action's primitive; a value that is none (a fuzzed goal, which the executor refuses) stays a number."""
    return Primitive(action.primitive) if action.primitive in tuple(Primitive) else int(action.primitive)


class GraphUnavailable(RuntimeError):
    """A service or action of the graph did not answer in time, or its server left."""


class GoneWatch:
    """Whether a server has been missing from the graph for ``grace_s`` on end (checked at most
    every ``period_s``): a node that died is dropped by DDS, and a call to it would otherwise wait
    its whole time-out (up to minutes for a goal). A blip of discovery is not a death."""

    def __init__(self, ready, grace_s: float = 5.0, period_s: float = 0.5):
        self.ready, self.grace_s, self.period_s = ready, grace_s, period_s
        self.missing_since: float | None = None
        self.checked = 0.0

    def for_good(self) -> bool:
        now = time.monotonic()
        if now - self.checked >= self.period_s:
            self.checked = now
            if self.ready():
                self.missing_since = None
            elif self.missing_since is None:
                self.missing_since = now
        return self.missing_since is not None and now - self.missing_since >= self.grace_s


class GraphClient:
    """Owns an rclpy context + node spun on a background thread; calls block with time-outs."""

    def __init__(self, name: str = "vpg_supervisor", use_sim_time: bool = True, cell: str = ""):
        """``cell``: drive the cell under /<cell> of a ``vpg launch --cells N`` graph (its services,
        its sim clock); "" the graph of one cell."""
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.cell = cell
        # In a cell the names and the sim clock are the cell's: /cell_1/vpg/execute, /cell_1/clock.
        self.node = Node(name, context=self.context, namespace=cell_namespace(cell) if cell else "",
                         cli_args=["--ros-args", "-r", "/clock:=clock"] if cell else None,
                         parameter_overrides=[rclpy.parameter.Parameter("use_sim_time", value=use_sim_time)])
        group = ReentrantCallbackGroup()
        self.reset_client = self.node.create_client(ResetScene, in_cell("/sim/reset"), callback_group=group)
        self.select_client = self.node.create_client(SelectAction, in_cell("/vpg/select_action"), callback_group=group)
        self.weights_client = self.node.create_client(Trigger, in_cell("/vpg/reset_weights"), callback_group=group)
        # What an operator uses at a stopped cell: the UR dashboard and the executor's re-arm.
        self.unlock_client = self.node.create_client(Trigger, in_cell(ur.DASHBOARD_UNLOCK_PROTECTIVE_STOP),
                                                     callback_group=group)
        self.play_client = self.node.create_client(Trigger, in_cell(ur.DASHBOARD_PLAY), callback_group=group)
        self.rearm_client = self.node.create_client(Trigger, in_cell(REARM_SERVICE), callback_group=group)
        self.execute_client = LockedActionClient(self.node, ExecutePrimitive, in_cell("/vpg/execute"),
                                                 callback_group=group)
        self.objects_left: int | None = None
        self.latest_scene_ns = 0
        self._lock = threading.Lock()
        self.node.create_subscription(SceneState, in_cell("/sim/scene_state"), self._scene_callback, 10,
                                      callback_group=group)
        # The learner's weights version (its training iteration); the learner sits at the root of a fleet.
        self.weights_version: int | None = None
        self.node.create_subscription(Int64, "/vpg/weights_version", self._weights_version_callback,
                                      QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                                 reliability=ReliabilityPolicy.RELIABLE), callback_group=group)
        self.executor = MultiThreadedExecutor(num_threads=3, context=self.context)
        self.executor.add_node(self.node)
        self._spin_thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._spin_thread.start()

    def name(self, documented: str) -> str:
        """A documented name as this client uses it (inside its cell)."""
        return cell_name(self.cell, documented)

    def _weights_version_callback(self, msg: Int64) -> None:
        self.weights_version = int(msg.data)

    def _scene_callback(self, msg: SceneState) -> None:
        with self._lock:
            self.objects_left = int(msg.objects_in_workspace)
            self.latest_scene_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def _call(self, client, request, timeout_s: float, what: str):
        future = client.call_async(request)
        deadline = time.monotonic() + timeout_s
        gone = GoneWatch(client.service_is_ready)
        while not future.done():
            if time.monotonic() > deadline or gone.for_good():
                client.remove_pending_request(future)
                raise GraphUnavailable(f"{what}: " + ("its server left the graph" if gone.for_good() else
                                                      f"no answer within {timeout_s:.0f} s"))
            time.sleep(0.002)
        return future.result()

    def wait_for_graph(self, timeout_s: float = 120.0, need_reset: bool = True) -> None:
        """Block until the services and the action of the graph are discovered."""
        deadline = time.monotonic() + timeout_s
        waits = [(self.select_client, self.name("/vpg/select_action")),
                 (self.weights_client, self.name("/vpg/reset_weights"))]
        if need_reset:
            waits.insert(0, (self.reset_client, self.name("/sim/reset")))
        for client, name in waits:
            if not client.wait_for_service(timeout_sec=max(0.1, deadline - time.monotonic())):
                raise GraphUnavailable(f"service {name} not available after {timeout_s:.0f} s: is the graph running?")
        if not self.execute_client.wait_for_server(timeout_sec=max(0.1, deadline - time.monotonic())):
            raise GraphUnavailable(f"action {self.name('/vpg/execute')} not available: is executor_node running?")

    def reset_scene(self, num_objects: int, test_case: str, seed: int, timeout_s: float = 120.0) -> int:
        response = self._call(self.reset_client, ResetScene.Request(num_objects=num_objects, test_case=test_case,
                                                                    seed=seed), timeout_s, "/sim/reset")
        if not response.success:
            raise RuntimeError(f"/sim/reset refused: {response.message}")
        with self._lock:
            self.objects_left = int(response.objects_in_workspace)
        return int(response.objects_in_workspace)

    def reset_weights(self, timeout_s: float = 60.0) -> None:
        response = self._call(self.weights_client, Trigger.Request(), timeout_s, "/vpg/reset_weights")
        if not response.success:
            raise RuntimeError(f"/vpg/reset_weights refused: {response.message}")

    def rearm_simulated_cell(self, timeout_s: float = 60.0) -> str:
        """Do what an operator does at a stopped cell, for a simulated one: unlock a protective stop
        (the driver allows it PROTECTIVE_STOP_UNLOCK_DELAY_S after the stop), play, then
        /vpg/rearm. Never for a real cell: there a person must look first. Returns the executor's
        answer; GraphUnavailable when the cell is not re-armed within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        last = ""
        for client, name in ((self.unlock_client, ur.DASHBOARD_UNLOCK_PROTECTIVE_STOP),
                             (self.play_client, ur.DASHBOARD_PLAY), (self.rearm_client, REARM_SERVICE)):
            while True:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise GraphUnavailable(f"{self.name(REARM_SERVICE)}: the cell was not re-armed within "
                                           f"{timeout_s:.0f} s (last answer: {name}: {last})")
                if not client.wait_for_service(timeout_sec=min(remaining, 5.0)):
                    last = "not available"
                    continue
                response = self._call(client, Trigger.Request(), remaining, self.name(name))
                last = response.message
                if response.success:
                    break
                time.sleep(0.5)  # e.g. unlocking too early after the stop: the driver says when
        return last

    def objects_left_after(self, stamp_ns: int, timeout_s: float = 10.0) -> int | None:
        """Objects in the workspace by the first /sim/scene_state newer than ``stamp_ns`` (None: no sim)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if self.latest_scene_ns > stamp_ns:
                    return self.objects_left
            time.sleep(0.01)
        return None

    def sim_now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def select(self, explore: bool, fresh_after_ns: int, timeout_s: float = 60.0):
        """A SelectAction response on a heightmap newer than ``fresh_after_ns`` (retries until then)."""
        deadline = time.monotonic() + timeout_s
        while True:
            response = self._call(self.select_client, SelectAction.Request(explore=explore), timeout_s,
                                  "/vpg/select_action")
            stamp = response.action.heightmap_stamp
            stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
            if response.success and stamp_ns > fresh_after_ns:
                return response
            if time.monotonic() > deadline:
                raise GraphUnavailable(f"/vpg/select_action gave no action on a fresh heightmap: {response.message}")
            time.sleep(0.05)

    def execute(self, action, timeout_s: float = 180.0) -> EpisodeStep:
        goal = ExecutePrimitive.Goal(action=action)
        send = self.execute_client.send_goal_async(goal)
        deadline = time.monotonic() + timeout_s
        gone = GoneWatch(self.execute_client.server_is_ready)
        while not send.done():
            if gone.for_good():
                raise GraphUnavailable(f"{self.name('/vpg/execute')}: executor_node left the graph before accepting")
            if time.monotonic() > deadline:
                raise GraphUnavailable("/vpg/execute did not accept the goal in time")
            time.sleep(0.005)
        handle = send.result()
        if not handle.accepted:
            return EpisodeStep(_primitive(action), False, False, 0.0, ok=False, message="goal rejected")
        result_future = handle.get_result_async()
        gone = GoneWatch(self.execute_client.server_is_ready)
        while not result_future.done():
            if gone.for_good():
                raise GraphUnavailable(f"{self.name('/vpg/execute')}: executor_node left the graph mid-goal")
            if time.monotonic() > deadline:
                handle.cancel_goal_async()
                raise GraphUnavailable(f"/vpg/execute did not finish within {timeout_s:.0f} s")
            time.sleep(0.01)
        result = result_future.result().result
        with self._lock:
            objects_left = self.objects_left
        return EpisodeStep(primitive=_primitive(action), grasp_success=result.grasp_success,
                           change_detected=result.change_detected, reward=result.reward,
                           objects_left=objects_left, ok=result.success, message=result.message,
                           gripper_width_m=result.gripper_width)
