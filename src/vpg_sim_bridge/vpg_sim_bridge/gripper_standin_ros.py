"""sim_node's OnRobot gripper driver stand-in: the ROS side of gripper_standin (which names the
interfaces and their sources). ``gripper_interface`` (a sim_node parameter, read at start)
chooses the tonydle finger-width topics, the official driver's action and state topics, or both.

The action server runs on a node of its own, named like the official driver's controller
(``gripper_controller``), with its own executor threads: its execute callback waits for the goal's
end, which must not hold up sim_node's single-threaded executor. Only sim_node's main thread
touches the cell: callbacks queue commands on ``commands``, and the main thread calls ``publish``
at the joint-state rate, which sends the states and ends goals by the controller's rules.
"""
from __future__ import annotations

import threading

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.qos import HistoryPolicy, QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from vpg_perception.ros_helper_node import HelperNode

from vpg_sim_bridge import gripper_standin as rules
from vpg_sim_bridge import ros_messages as conv
from vpg_perception.ros_names import in_cell

# SensorDataQoS, keep last 1: the official driver's GripperState publisher.
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=qos_profile_sensor_data.reliability,
                       durability=qos_profile_sensor_data.durability)


class _Goal:
    def __init__(self, handle, target_m: float):
        self.handle, self.target_m = handle, target_m
        self.done = threading.Event()
        self.end: rules.GoalEnd | None = None
        self.canceled = self.preempted = False
        self.monitor: rules.GoalMonitor | None = None


class GripperDriverStandIn:
    """The gripper interfaces of ``node`` (sim_node) on ``cell`` (a SimCell)."""

    def __init__(self, node, cell, commands):
        self._cell, self._commands, self._log = cell, commands, node.get_logger().get_child("gripper")
        self.interface = rules.check_interface(node.declare_parameter("gripper_interface", rules.FINGER_WIDTH_TOPIC).value)
        self._stall_timeout_s = float(node.declare_parameter("gripper_stall_timeout_s", rules.STALL_TIMEOUT_S).value)
        self._stopping = threading.Event()
        self._finger_pub = self._joint_pub = self._state_pub = self._server = self._action_helper = None
        # Main thread only.
        self._active: _Goal | None = None
        self._last: tuple[float, float] | None = None
        if rules.serves_topic(self.interface):
            self._finger_pub = node.create_publisher(JointState, in_cell(rules.TOPIC_STATES), 10)
            node.create_subscription(Float64MultiArray, in_cell(rules.TOPIC_COMMANDS), self._topic_command, 10)
        if rules.serves_action(self.interface):
            self._serve_action(node)

    def _serve_action(self, node) -> None:
        from control_msgs.action import ParallelGripperCommand
        self._result_type = ParallelGripperCommand.Result
        self._joint_pub = node.create_publisher(JointState, in_cell(rules.ACTION_STATES), qos_profile_sensor_data)
        try:
            from onrobot_gripper_msgs.msg import GripperState
        except ImportError as error:
            self._log.warning(f"onrobot_gripper_msgs is not installed ({error}): no {rules.STATE_TOPIC}")
        else:
            self._state_type = GripperState
            self._state_pub = node.create_publisher(GripperState, in_cell(rules.STATE_TOPIC), STATE_QOS)
        # Threads for a waiting execute callback (a running goal and its preemptor) and the goal and
        # cancel callbacks besides.
        self._action_helper = HelperNode(rules.ACTION_CONTROLLER_NODE, node.context, threads=3)
        self._server = ActionServer(self._action_helper.node, ParallelGripperCommand, in_cell(rules.ACTION_NAME), self._execute,
                                    goal_callback=self._goal_callback, cancel_callback=self._cancel_callback,
                                    callback_group=ReentrantCallbackGroup())
        self._action_helper.start()

    def close(self) -> None:
        """End waiting goals, stop the threads, destroy the node (before the context goes)."""
        self._stopping.set()
        if self._action_helper is not None:
            self._action_helper.stop()
            self._server.destroy()
            self._action_helper.close()

    # --- sim_node's executor: the topic command ------------------------------------------------
    def _topic_command(self, msg: Float64MultiArray) -> None:
        try:
            width = rules.width_command(msg.data)
        except ValueError as error:
            self._log.error(f"{error}; ignored")
            return
        self._commands.put(lambda: self._cell.command_gripper(width))

    # --- the action's executor threads ---------------------------------------------------------
    def _goal_callback(self, goal) -> GoalResponse:
        why = rules.check_goal(goal.command.name, goal.command.position)
        if why is not None:
            self._log.error(why)
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _cancel_callback(self, handle) -> CancelResponse:
        self._commands.put(lambda: self._cancel(handle))
        return CancelResponse.ACCEPT

    def _execute(self, handle):
        goal = _Goal(handle, float(handle.request.command.position[0]))
        self._commands.put(lambda: self._start(goal))
        while not goal.done.wait(0.05):
            if self._stopping.is_set():
                break
        result = self._result_type()
        end = goal.end
        if end is not None:
            # As ros2_controllers fills it: position and effort of its one joint, no name.
            result.state = JointState(position=[end.position_m], effort=[0.0])
            result.reached_goal, result.stalled = end.reached_goal, end.stalled
        if goal.canceled and handle.is_cancel_requested:
            handle.canceled()
        elif end is not None and end.succeeded:
            handle.succeed()
        else:
            handle.abort()
        return result

    # --- sim_node's main thread ----------------------------------------------------------------
    def _start(self, goal: _Goal) -> None:
        if self._active is not None:
            self._active.preempted = True
            self._active.done.set()
        self._active = goal
        goal.monitor = rules.GoalMonitor(goal.target_m, self._cell.sim_time_s, stall_timeout_s=self._stall_timeout_s)
        self._cell.command_gripper(goal.target_m)

    def _cancel(self, handle) -> None:
        goal = self._active
        if goal is not None and goal.handle is handle:
            # The controller holds where the fingers are.
            self._cell.command_gripper(self._cell.gripper_width())
            goal.canceled = True
            self._active = None
            goal.done.set()

    def publish(self, stamp) -> None:
        """The gripper's states at ``stamp`` (sim time), and the end of a goal that is done."""
        width = self._cell.gripper_width()
        if self._finger_pub is not None:
            self._finger_pub.publish(conv.joint_state(stamp, [rules.TOPIC_JOINT], [width]))
        if self._joint_pub is None:
            return
        speed = self._cell.gripper.speed_m_s()
        # The stall and grip rules read the opening's change between publications: the joint
        # velocity of fingers squeezing an object in PyBullet jitters well above a stall speed.
        now_s = self._cell.sim_time_s
        last, self._last = self._last, (now_s, width)
        rate = (width - last[1]) / (now_s - last[0]) if last is not None and now_s > last[0] else speed
        angle = rules.mechanism_angle(width)
        msg = JointState(name=[rules.TASK_JOINT, rules.MECHANISM_JOINT], position=[width, angle],
                         velocity=[speed, rules.mechanism_angle(speed)])
        msg.header.stamp = stamp
        self._joint_pub.publish(msg)
        target = self._cell.gripper.target_width_m
        if self._state_pub is not None:
            self._state_pub.publish(self._gripper_state(stamp, width, rate, angle, target))
        goal = self._active
        if goal is not None:
            end = goal.monitor.update(now_s, width, rate)
            if end is not None:
                goal.end, self._active = end, None
                goal.done.set()

    def _gripper_state(self, stamp, width: float, speed: float, angle: float, target: float):
        state = self._state_type()
        t = self._state_type
        state.header.stamp = stamp
        state.model, state.finger_profile_name = "rg2", "rg2_standard"
        state.received_time = stamp
        state.task_aperture_valid, state.task_aperture = True, width
        state.task_velocity_valid, state.task_velocity = True, speed
        state.mechanism_dimension = t.DIMENSION_ANGULAR
        state.mechanism_position_valid, state.mechanism_position = True, angle
        state.mechanism_velocity_valid, state.mechanism_velocity = True, rules.mechanism_angle(speed)
        state.busy = abs(speed) >= rules.GRIP_STILL_M_S
        state.grip_detected = rules.grip_detected(width, target, speed)
        state.safety_status_valid = True
        state.connection_state = t.CONNECTION_ACTIVE
        state.mapping_validity, state.mapping_source = t.MAPPING_VALID, t.MAPPING_SOURCE_DEVICE_COMPENSATED
        return state
