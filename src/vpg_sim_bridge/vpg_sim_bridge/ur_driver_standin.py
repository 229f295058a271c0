"""sim_node's UR driver stand-in at the ROS edge: the io_and_status_controller topics, the speed
scaling broadcaster, the dashboard_client services and the stand-in's parameters, around the pure
state machine ``ur_driver_state.UrDriverState`` (docs/ur_driver_standin.md).

Threads: the dashboard services and the parameter callback run in the executor thread, the physics
loop in the main thread; both go through ``lock``. Only the main thread touches the cell
(``sync``, ``check_force``, ``trajectory_allowed``).
"""
from __future__ import annotations

import dataclasses
import threading

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from std_msgs.msg import Bool, Float64
from std_srvs.srv import Trigger
from ur_dashboard_msgs.msg import RobotMode, SafetyMode

from vpg_perception import ur_driver_interface as ur
from vpg_sim_bridge import ur_driver_state as state
from vpg_perception.ros_names import in_cell

# name: (default, description, settable at run time). Mirrored in config/sim_cell.yaml's sim_node
# section; the run-time ones are test hooks (what the pendant, a safeguard or an e-stop would do),
# commands rather than readings: the state itself is on the driver's topics.
PARAMETERS = {
    "speed_slider_percent": (100.0, "The pendant's speed slider, 0-100 %: trajectory time runs at this "
                                    "fraction (the driver's speed scaling).", True),
    "safety_mode": (ur.SAFETY_MODE_NORMAL, "Force the robot's safety mode (ur_dashboard_msgs/SafetyMode: 1 NORMAL, "
                                           "3 PROTECTIVE_STOP, 5 SAFEGUARD_STOP, 7 ROBOT_EMERGENCY_STOP ...), at "
                                           "start and at run time. A stopping mode pauses the program; back to 1, "
                                           "the program stays paused until /dashboard_client/play.", True),
    "robot_mode": (ur.ROBOT_MODE_RUNNING, "Force the robot mode (ur_dashboard_msgs/RobotMode: 3 POWER_OFF, 5 IDLE, "
                                          "7 RUNNING ...), at start and at run time; leaving RUNNING stops the "
                                          "program.", True),
    "program_running_at_start": (True, "The External Control program plays at start (else it is stopped until "
                                       "/dashboard_client/play).", False),
    "protective_stop_force_n": (150.0, "Protective stop when the mean contact |F| of 3 control cycles passes this "
                                       "(N; the UR5 safety configuration's default Normal-mode force limit is "
                                       "150 N); 0 = never.", True),
}
CHECKS = {"speed_slider_percent": state.check_slider_percent, "safety_mode": state.check_safety_mode,
          "robot_mode": state.check_robot_mode, "protective_stop_force_n": state.check_force_limit}
# Numbers typed loosely: "speed_slider_percent: 30" in a YAML file is an integer.
_LOOSE_NUMBERS = ("speed_slider_percent", "protective_stop_force_n")


class UrDriverStandIn:
    """The driver's status interface for ``node``, on ``cell`` (a SimCell)."""

    def __init__(self, node: Node, cell):
        self._node = node
        self._cell = cell
        value = {}
        for name, (default, description, runtime) in PARAMETERS.items():
            descriptor = ParameterDescriptor(description=description, read_only=not runtime,
                                             dynamic_typing=name in _LOOSE_NUMBERS)
            value[name] = node.declare_parameter(name, default, descriptor).value
        settings = state.StandInSettings(protective_stop_force_n=state.check_force_limit(
            value["protective_stop_force_n"]))
        self.lock = threading.Lock()
        self.driver = state.UrDriverState(settings, program_running=bool(value["program_running_at_start"]),
                                          robot_mode=value["robot_mode"], safety_mode=value["safety_mode"],
                                          slider_percent=value["speed_slider_percent"], now_s=cell.sim_time_s)
        self._seen_deactivations = self._seen_halts = 0
        self._published: state.Status | None = None
        self._logged_event = ""
        self.program_running_pub = node.create_publisher(Bool, in_cell(ur.PROGRAM_RUNNING_TOPIC), ur.LATCHED_STATUS_QOS)
        self.robot_mode_pub = node.create_publisher(RobotMode, in_cell(ur.ROBOT_MODE_TOPIC), ur.LATCHED_STATUS_QOS)
        self.safety_mode_pub = node.create_publisher(SafetyMode, in_cell(ur.SAFETY_MODE_TOPIC), ur.LATCHED_STATUS_QOS)
        self.speed_scaling_pub = node.create_publisher(Float64, in_cell(ur.SPEED_SCALING_TOPIC), ur.SPEED_SCALING_QOS)
        d = self.driver
        for service, command in ((ur.DASHBOARD_PLAY, d.play), (ur.DASHBOARD_PAUSE, d.pause), (ur.DASHBOARD_STOP, d.stop),
                                 (ur.DASHBOARD_UNLOCK_PROTECTIVE_STOP,
                                  lambda: d.unlock_protective_stop(self._cell.sim_time_s)),
                                 (ur.DASHBOARD_POWER_ON, d.power_on), (ur.DASHBOARD_POWER_OFF, d.power_off),
                                 (ur.DASHBOARD_BRAKE_RELEASE, d.brake_release)):
            node.create_service(Trigger, in_cell(service), lambda request, response, c=command, s=service:
                                self.dashboard_callback(s, c, response))
        node.get_logger().info(
            f"UR driver stand-in: program {d.program_state}, robot mode {ur.robot_mode_name(d.robot_mode)}, "
            f"safety mode {ur.safety_mode_name(d.safety_mode)}, speed slider {d.slider_percent:g} %, "
            f"protective stop above {settings.protective_stop_force_n:g} N")

    # --- executor thread ---------------------------------------------------------------------
    def dashboard_callback(self, service: str, command, response: Trigger.Response) -> Trigger.Response:
        with self.lock:
            answer = command()
        response.success, response.message = answer.success, answer.message
        # Two call sites: rclpy refuses one logging call whose severity changes between calls.
        if answer.success:
            self._node.get_logger().info(f"{service}: done: {answer.message}")
        else:
            self._node.get_logger().warning(f"{service}: refused: {answer.message}", throttle_duration_sec=1.0)
        return response

    def check_parameter(self, name: str, value):
        """The checked value of a run-time parameter; ValueError says what is wrong."""
        return CHECKS[name](value)

    def apply_parameter(self, name: str, value) -> None:
        with self.lock:
            if name == "speed_slider_percent":
                self.driver.set_slider_percent(value)
            elif name == "safety_mode":
                self.driver.set_safety_mode(value, self._cell.sim_time_s)
            elif name == "robot_mode":
                self.driver.set_robot_mode(value)
            else:
                self.driver.settings = dataclasses.replace(self.driver.settings, protective_stop_force_n=value)

    # --- main thread -------------------------------------------------------------------------
    def trajectory_allowed(self) -> bool:
        """The scaled trajectory controller is active (it drops topic trajectories when it is not)."""
        with self.lock:
            return self.driver.controller_active

    def sync(self) -> None:
        """Before each physics step: trajectory time scale, stops, and the status topics on change."""
        with self.lock:
            self.driver.advance(self._cell.time_step_s)
            scale = self.driver.speed_scaling
            deactivations, halts = self.driver.deactivations, self.driver.halts
            status, event = self.driver.status(), self.driver.last_event
        self._cell.trajectory_time_scale = scale
        stopped = deactivations != self._seen_deactivations or halts != self._seen_halts
        if deactivations != self._seen_deactivations:
            # controller_stopper deactivated the trajectory controller: its trajectory is gone.
            self._cell.stop_trajectory()
        elif halts != self._seen_halts:
            self._cell.hold_position()
        self._seen_deactivations, self._seen_halts = deactivations, halts
        if event and event != self._logged_event:
            self._logged_event = event
            if stopped:
                self._node.get_logger().warning(f"UR stand-in: {event}; the arm holds")
            else:
                self._node.get_logger().info(f"UR stand-in: {event}")
        last = self._published
        if last is None or status.program_running != last.program_running:
            self.program_running_pub.publish(Bool(data=status.program_running))
        if last is None or status.robot_mode != last.robot_mode:
            self.robot_mode_pub.publish(RobotMode(mode=status.robot_mode))
        if last is None or status.safety_mode != last.safety_mode:
            self.safety_mode_pub.publish(SafetyMode(mode=status.safety_mode))
        self._published = status

    def publish_speed_scaling(self) -> None:
        with self.lock:
            percent = self.driver.speed_scaling_percent
        self.speed_scaling_pub.publish(Float64(data=percent))

    @property
    def guards_force(self) -> bool:
        return self.driver.settings.protective_stop_force_n > 0

    def check_force(self, force_n: float) -> None:
        """One control cycle's contact |F| (N), for the protective stop."""
        with self.lock:
            self.driver.check_force(force_n, self._cell.sim_time_s)

    def diagnostics(self) -> dict:
        with self.lock:
            d = self.driver
            return {"ur_program": d.program_state, "ur_robot_mode": ur.robot_mode_name(d.robot_mode),
                    "ur_safety_mode": ur.safety_mode_name(d.safety_mode),
                    "ur_speed_scaling_percent": f"{d.speed_scaling_percent:.1f}"}
