"""A peer process for the foundation tests: serves every vpg_interfaces service and the action,
and publishes 640x480 images, so the tests exercise our types over real Fast DDS between processes.
Answers are computed from the request (not constants) so a round trip proves the payload crossed."""
import sys
import time

import numpy as np
import rclpy
from rclpy.action import ActionServer
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image
from vpg_interfaces.action import ExecutePrimitive
from vpg_interfaces.msg import Action
from vpg_interfaces.srv import ResetScene, SelectAction


class InterfaceEchoServer(Node):
    def __init__(self):
        super().__init__("interface_echo_server")
        self.declare_parameter("probe", 0)
        self.create_service(SelectAction, "/vpg/select_action", self.select_callback)
        self.create_service(ResetScene, "/sim/reset", self.reset_callback)
        self.action_server = ActionServer(self, ExecutePrimitive, "/vpg/execute", self.execute_callback)
        self.image_pub = self.create_publisher(Image, "/camera/camera/color/image_raw",
                                               QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
        self.sequence = 0
        self.create_timer(0.05, self.image_callback)

    def select_callback(self, request, response):
        response.success = True
        allowed = list(request.allowed_primitives) or [Action.PUSH, Action.GRASP]
        response.action.primitive = allowed[-1]
        response.action.explored = request.explore
        response.action.rotation_index = len(allowed)
        response.message = f"allowed={allowed}"
        return response

    def reset_callback(self, request, response):
        response.success = True
        response.objects_in_workspace = request.num_objects
        response.message = f"seed={request.seed} test_case={request.test_case}"
        return response

    def execute_callback(self, goal_handle):
        for phase in ("approach", "descend", "close", "lift"):
            feedback = ExecutePrimitive.Feedback()
            feedback.phase = phase
            goal_handle.publish_feedback(feedback)
            time.sleep(0.05)  # a phase of a real primitive takes time; feedback is not a burst
        goal_handle.succeed()
        result = ExecutePrimitive.Result()
        result.success = True
        result.grasp_success = goal_handle.request.action.primitive == Action.GRASP
        result.reward = 1.0 if result.grasp_success else 0.0
        result.message = f"row={goal_handle.request.action.pixel_row}"
        return result

    def image_callback(self):
        self.sequence += 1
        frame = np.zeros((480, 640, 3), np.uint8)
        frame[:, :, 0] = self.sequence % 256
        frame[240, 320] = (1, 2, 3)
        msg = Image(height=480, width=640, encoding="rgb8", is_bigendian=0, step=640 * 3)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = "camera_color_optical_frame"
        msg.data = frame.tobytes()
        self.image_pub.publish(msg)


def main():
    rclpy.init()
    node = InterfaceEchoServer()
    executor = MultiThreadedExecutor()
    executor.add_node(node)
    print("interface_echo_server ready", flush=True)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
