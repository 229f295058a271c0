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
from std_srvs.srv import Trigger
from vpg_interfaces.action import ExecutePrimitive
from vpg_interfaces.msg import SceneState
from vpg_interfaces.srv import ResetScene, SelectAction

from vpg_executor.ros_action_client import LockedActionClient
from vpg_perception.task import Primitive

from vpg_bringup.episode import EpisodeStep


def _primitive(action):
    """The action's primitive; a value that is none (a fuzzed goal, which the executor refuses) stays a number."""
    return Primitive(action.primitive) if action.primitive in tuple(Primitive) else int(action.primitive)


class GraphUnavailable(RuntimeError):
    """A service or action of the graph did not answer in time."""


class GraphClient:
    """Owns an rclpy context + node spun on a background thread; calls block with time-outs."""

    def __init__(self, name: str = "vpg_supervisor", use_sim_time: bool = True):
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context,
                         parameter_overrides=[rclpy.parameter.Parameter("use_sim_time", value=use_sim_time)])
        group = ReentrantCallbackGroup()
        self.reset_client = self.node.create_client(ResetScene, "/sim/reset", callback_group=group)
        self.select_client = self.node.create_client(SelectAction, "/vpg/select_action", callback_group=group)
        self.weights_client = self.node.create_client(Trigger, "/vpg/reset_weights", callback_group=group)
        self.execute_client = LockedActionClient(self.node, ExecutePrimitive, "/vpg/execute", callback_group=group)
        self.objects_left: int | None = None
        self.latest_scene_ns = 0
        self._lock = threading.Lock()
        self.node.create_subscription(SceneState, "/sim/scene_state", self._scene_callback, 10, callback_group=group)
        self.executor = MultiThreadedExecutor(num_threads=3, context=self.context)
        self.executor.add_node(self.node)
        self._spin_thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._spin_thread.start()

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
        while not future.done():
            if time.monotonic() > deadline:
                client.remove_pending_request(future)
                raise GraphUnavailable(f"{what}: no answer within {timeout_s:.0f} s")
            time.sleep(0.002)
        return future.result()

    def wait_for_graph(self, timeout_s: float = 120.0, need_reset: bool = True) -> None:
        """Block until the services and the action of the graph are discovered."""
        deadline = time.monotonic() + timeout_s
        waits = [(self.select_client, "/vpg/select_action"), (self.weights_client, "/vpg/reset_weights")]
        if need_reset:
            waits.insert(0, (self.reset_client, "/sim/reset"))
        for client, name in waits:
            if not client.wait_for_service(timeout_sec=max(0.1, deadline - time.monotonic())):
                raise GraphUnavailable(f"service {name} not available after {timeout_s:.0f} s: is the graph running?")
        if not self.execute_client.wait_for_server(timeout_sec=max(0.1, deadline - time.monotonic())):
            raise GraphUnavailable("action /vpg/execute not available: is executor_node running?")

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
        while not send.done():
            if time.monotonic() > deadline:
                raise GraphUnavailable("/vpg/execute did not accept the goal in time")
            time.sleep(0.005)
        handle = send.result()
        if not handle.accepted:
            return EpisodeStep(_primitive(action), False, False, 0.0, ok=False, message="goal rejected")
        result_future = handle.get_result_async()
        while not result_future.done():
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
