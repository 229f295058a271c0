"""The Universal Robots ROS 2 driver's (jazzy) status interface, as the executor and the sim read it.

One place for the names, types, QoS and units of the real driver, so that ``executor_node``
(which checks them before every motion) and ``sim_node`` (which offers them as a stand-in) cannot
drift apart. It lives here, in vpg_perception, because both vpg_executor and vpg_sim_bridge depend
on it and vpg_executor already depends on vpg_sim_bridge (so the sim cannot import the executor).
Each fact names its upstream source (docs/ur_driver_standin.md lists them all).

The names and numbers below are plain Python, so pure library code can use them without rclpy. The
QoS profiles and message classes resolve on first use (module ``__getattr__``), importing rclpy and
ur_dashboard_msgs only then.
"""
from __future__ import annotations

__all__ = ["PROGRAM_RUNNING_TOPIC", "ROBOT_MODE_TOPIC", "SAFETY_MODE_TOPIC", "SPEED_SCALING_TOPIC",
           "SPEED_SCALING_UNIT", "SPEED_SCALING_FULL", "TRAJECTORY_TOPIC", "DASHBOARD_PLAY", "DASHBOARD_PAUSE",
           "DASHBOARD_STOP", "DASHBOARD_UNLOCK_PROTECTIVE_STOP", "DASHBOARD_POWER_ON", "DASHBOARD_POWER_OFF",
           "DASHBOARD_BRAKE_RELEASE", "PROTECTIVE_STOP_UNLOCK_DELAY_S", "ROBOT_MODE_NAMES", "ROBOT_MODE_POWER_OFF",
           "ROBOT_MODE_IDLE", "ROBOT_MODE_RUNNING", "SAFETY_MODE_NAMES", "SAFETY_MODE_NORMAL", "SAFETY_MODE_REDUCED",
           "SAFETY_MODE_PROTECTIVE_STOP", "SAFETY_MODE_SAFEGUARD_STOP", "SAFETY_MODES_MOVING", "robot_mode_name",
           "safety_mode_name", "LATCHED_STATUS_QOS", "SPEED_SCALING_QOS", "PROGRAM_RUNNING_TYPE", "ROBOT_MODE_TYPE",
           "SAFETY_MODE_TYPE", "SPEED_SCALING_TYPE", "DASHBOARD_TYPE"]

# --- io_and_status_controller (ur_controllers/src/gpio_controller.cpp) -------------------------
# Published on change only (try_publish_on_change), reliable + transient-local ("qos_latched",
# built from rclcpp::SystemDefaultsQoS), so a late subscriber gets the current value at once.
PROGRAM_RUNNING_TOPIC = "/io_and_status_controller/robot_program_running"  # std_msgs/Bool
ROBOT_MODE_TOPIC = "/io_and_status_controller/robot_mode"  # ur_dashboard_msgs/RobotMode
SAFETY_MODE_TOPIC = "/io_and_status_controller/safety_mode"  # ur_dashboard_msgs/SafetyMode

# --- speed_scaling_state_broadcaster (ur_controllers/src/speed_scaling_state_broadcaster.cpp) ---
# std_msgs/Float64, the hardware's speed_scaling_factor x 100: a PERCENTAGE (100.0 = full speed),
# at state_publish_rate (100 Hz, ur_robot_driver/config/ur_controllers.yaml), rclcpp::SystemDefaultsQoS.
# It is the pendant's speed slider times the controller's own scaling; 0 while the program is paused
# or the robot is stopped (protective stop, e-stop). After a resume it ramps up by 1 % of full
# speed per control cycle (ur_robot_driver/src/hardware_interface.cpp, pausing_ramp_up_increment_).
SPEED_SCALING_TOPIC = "/speed_scaling_state_broadcaster/speed_scaling"
SPEED_SCALING_UNIT = "percent"
SPEED_SCALING_FULL = 100.0  # the value at full speed, in SPEED_SCALING_UNIT

# --- scaled_joint_trajectory_controller (ur_controllers/src/scaled_joint_trajectory_controller.cpp)
# Trajectory time advances by period x scaling, so a trajectory of duration T takes T / scaling.
# While the controller is inactive (controller_stopper deactivates it when the program stops),
# topic trajectories are dropped without a word (joint_trajectory_controller topic_callback).
TRAJECTORY_TOPIC = "/scaled_joint_trajectory_controller/joint_trajectory"

# --- dashboard_client (ur_robot_driver/src/dashboard_client_ros.cpp), all std_srvs/Trigger -----
# The response's message is the dashboard server's reply (e.g. "Starting program"); a reply that is
# not the expected one gives success=False and "Expected: <reply>, but received: <what came>".
DASHBOARD_PLAY = "/dashboard_client/play"
DASHBOARD_PAUSE = "/dashboard_client/pause"
DASHBOARD_STOP = "/dashboard_client/stop"
DASHBOARD_UNLOCK_PROTECTIVE_STOP = "/dashboard_client/unlock_protective_stop"
DASHBOARD_POWER_ON = "/dashboard_client/power_on"
DASHBOARD_POWER_OFF = "/dashboard_client/power_off"
DASHBOARD_BRAKE_RELEASE = "/dashboard_client/brake_release"
# The controller refuses "unlock protective stop" until this long after the stop (UR Dashboard
# Server manual: "Cannot unlock protective stop until 5s after occurrence").
PROTECTIVE_STOP_UNLOCK_DELAY_S = 5.0

# --- ur_dashboard_msgs/RobotMode and SafetyMode (constants as in the .msg files) ----------------
ROBOT_MODE_NAMES = {-1: "NO_CONTROLLER", 0: "DISCONNECTED", 1: "CONFIRM_SAFETY", 2: "BOOTING", 3: "POWER_OFF",
                    4: "POWER_ON", 5: "IDLE", 6: "BACKDRIVE", 7: "RUNNING", 8: "UPDATING_FIRMWARE"}
ROBOT_MODE_POWER_OFF = 3
ROBOT_MODE_IDLE = 5
ROBOT_MODE_RUNNING = 7
SAFETY_MODE_NAMES = {1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP", 4: "RECOVERY", 5: "SAFEGUARD_STOP",
                     6: "SYSTEM_EMERGENCY_STOP", 7: "ROBOT_EMERGENCY_STOP", 8: "VIOLATION", 9: "FAULT",
                     10: "VALIDATE_JOINT_ID", 11: "UNDEFINED_SAFETY_MODE", 12: "AUTOMATIC_MODE_SAFEGUARD_STOP",
                     13: "SYSTEM_THREE_POSITION_ENABLING_STOP"}
SAFETY_MODE_NORMAL = 1
SAFETY_MODE_REDUCED = 2
SAFETY_MODE_PROTECTIVE_STOP = 3
SAFETY_MODE_SAFEGUARD_STOP = 5
# The safety modes in which the arm may move (REDUCED: slower limits, still moving).
SAFETY_MODES_MOVING = (SAFETY_MODE_NORMAL, SAFETY_MODE_REDUCED)


def robot_mode_name(mode: int) -> str:
    return ROBOT_MODE_NAMES.get(int(mode), f"unknown robot mode {int(mode)}")


def safety_mode_name(mode: int) -> str:
    return SAFETY_MODE_NAMES.get(int(mode), f"unknown safety mode {int(mode)}")


def _latched_status_qos():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    # rclcpp::SystemDefaultsQoS is KeepLast(0), which the RMW reads as its own default depth
    # (Fast DDS: 1); for a latched topic only the last value matters anyway.
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _speed_scaling_qos():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    # What the broadcaster offers through Fast DDS with rclcpp::SystemDefaultsQoS: reliable. A
    # subscriber should ask for volatile (a transient-local request would not match every RMW's
    # default) and keep few samples: only the newest scaling matters.
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def _bool():
    from std_msgs.msg import Bool
    return Bool


def _float64():
    from std_msgs.msg import Float64
    return Float64


def _robot_mode():
    from ur_dashboard_msgs.msg import RobotMode
    return RobotMode


def _safety_mode():
    from ur_dashboard_msgs.msg import SafetyMode
    return SafetyMode


def _trigger():
    from std_srvs.srv import Trigger
    return Trigger


# Resolved on first access: LATCHED_STATUS_QOS (publish and subscribe the three status topics with
# it), SPEED_SCALING_QOS, and the types PROGRAM_RUNNING_TYPE (std_msgs/Bool), ROBOT_MODE_TYPE,
# SAFETY_MODE_TYPE (ur_dashboard_msgs), SPEED_SCALING_TYPE (std_msgs/Float64), DASHBOARD_TYPE
# (std_srvs/Trigger).
_LAZY = {"LATCHED_STATUS_QOS": _latched_status_qos, "SPEED_SCALING_QOS": _speed_scaling_qos,
         "PROGRAM_RUNNING_TYPE": _bool, "ROBOT_MODE_TYPE": _robot_mode, "SAFETY_MODE_TYPE": _safety_mode,
         "SPEED_SCALING_TYPE": _float64, "DASHBOARD_TYPE": _trigger}


def __getattr__(name: str):
    if name in _LAZY:
        value = _LAZY[name]()
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
