"""policy_node: serves /vpg/select_action on the latest /vpg/heightmap, learns online from
/vpg/transitions (training mode, on its own thread), publishes Q heat maps for viewers and
resets its weights on /vpg/reset_weights. The work is done by PolicyCore (no ROS there).
With ``cells: cell_1,cell_2`` one node is the learner of a fleet: it serves and learns from every
cell's /cell_<k>/vpg/... names, keeps each cell's heightmaps apart and shares one network and one
replay; /vpg/weights_version (std_msgs/Int64, latched) says which weights decide now.
Every select_action request is answered: with an action, a reason, or "busy" when two are already
in hand. A weights value that names no file, or that ROS precedence overrode, stops the node at
start (exit 2, one line), as does a checkpoint that is not safe to load."""
from __future__ import annotations

import os
import queue
import sys
import threading

import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos import DurabilityPolicy
from sensor_msgs.msg import Image
from std_msgs.msg import Int64
from std_srvs.srv import Trigger
from vpg_interfaces.msg import Heightmap, Transition as TransitionMsg
from vpg_interfaces.srv import SelectAction
from vpg_perception.cell_config import ROBOT_FRAME, builtin_cell_parameters
from vpg_perception.ros_helper_node import HelperNode
from vpg_perception.ros_names import cell_name, cell_namespace, in_cell
from vpg_perception.ros_conversions import msg_to_heightmap, numpy_to_image, stamp_to_ns
from vpg_perception.task import Primitive

from .action_selection import q_map_heat_image
from .checkpoint import CheckpointError
from .config import CELL_PARAMETERS, PolicyConfig, field_defaults, heightmap_size_px
from .policy_core import LATEST_CHECKPOINT, PolicyCore, PolicyUnavailable, reset_refusal
from .weights_parameter import check_weights, command_line_weights

NODE_PARAMETERS = {"weights": "weights/vpg_default.pt", "checkpoint_dir": "", "resume": False, "training": False,
                   "max_heightmap_age_s": 10.0, "save_interval": 50, "heightmap_buffer": 16, "publish_q_maps": True, "cells": ""}
# /vpg/weights_version: the latest value for a late subscriber (a recorder, a cell that starts later).
WEIGHTS_VERSION_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                 reliability=ReliabilityPolicy.RELIABLE)
# /vpg/select_action: one decision runs at a time (they share the network) and one more may wait
# for it; a further request is answered at once with success=false "busy ...". So at most two
# executor threads are ever in this service, the rest keep taking requests, and every request is
# answered. The old mutually exclusive group left requests untaken in the service queue while a
# decision ran, and its default depth of 10 overwrote all but the newest 10 of them.
SELECT_IN_HAND = 2
# Deep enough that a burst of concurrent callers is held until the executor takes it (and that as
# many answers fit in the reply queue): the requests are a few bytes each.
SELECT_QUEUE_DEPTH = 256
# Heightmaps held for the callback (350 kB each): slack for an executor whose threads are all busy
# for a moment, so that the frame a Transition will name "after" is not overwritten by newer ones.
HEIGHTMAP_DEPTH = 4
# How long a Transition waits for its "after" heightmap, which may arrive after it (wall time, s):
# 2 s dropped one of 6 with two cells on 2 cores.
TRANSITION_WAIT_S = 5.0


class PolicyNode(Node):
    def __init__(self, argv: list[str] | None = None):
        super().__init__("policy_node")
        # The cell's "/**" parameters first: the grid size, and the jaw that the jaw_* fields default
        # to (a jaw_* value given to this node, e.g. a checkpoint's by `vpg evaluate`, still wins).
        cell = {name: self.declare_parameter(name, default).value
                for name, default in builtin_cell_parameters(CELL_PARAMETERS).items()}
        values = {name: self.declare_parameter(name, default).value for name, default in field_defaults(cell).items()}
        p = {name: self.declare_parameter(name, default).value for name, default in NODE_PARAMETERS.items()}
        self.params = p
        given = command_line_weights(sys.argv if argv is None else argv, self.get_fully_qualified_name())
        weights = check_weights(p["weights"], given, self.get_name())
        try:
            self.core = PolicyCore(PolicyConfig.from_mapping(values), heightmap_size_px(cell), p["heightmap_buffer"],
                                   weights, p["checkpoint_dir"], p["resume"])
        except CheckpointError as error:
            resumed = p["resume"] and p["checkpoint_dir"] and os.path.isfile(
                os.path.join(p["checkpoint_dir"], LATEST_CHECKPOINT))
            field = f"checkpoint_dir (resume from its {LATEST_CHECKPOINT})" if resumed else "weights"
            raise CheckpointError(f"parameter {field}: {error}; not starting") from error
        c = self.core.config
        self.get_logger().info(f"{c.architecture()} on {self.core.trainer.device}, "
                               f"training={p['training']}, iteration {self.core.iteration}; jaw opening "
                               f"{c.jaw_opening_m} m, pad {c.jaw_pad_width_m} m, depth {c.jaw_grasp_depth_m} m")
        self.train_queue: "queue.Queue" = queue.Queue(maxsize=32)
        self.stop = threading.Event()
        self.cells = parse_cells(p["cells"])
        self.select_slots = threading.Semaphore(SELECT_IN_HAND)
        self.q_publishers = {}
        # Heightmaps and transitions on a thread of their own: on the services' executor a starved
        # callback (two cells at 10 Hz, decisions and training beside) let newer heightmaps overwrite
        # the ones Transitions name, and those transitions were dropped.
        self.inputs = HelperNode(f"_{self.get_name()}_inputs", self.context)
        for cell in self.cells:
            self._serve_cell(cell)
        self.inputs.start()
        self.weights_version_pub = self.create_publisher(Int64, in_cell("/vpg/weights_version"), WEIGHTS_VERSION_QOS)
        self.publish_weights_version()
        if self.cells != [""]:
            self.get_logger().info(f"learner of {len(self.cells)} cells: {', '.join(self.cells)}")
        self.trainer_thread = threading.Thread(target=self.training_loop, daemon=True)
        self.trainer_thread.start()
        # /clock (100 Hz under use_sim_time) on a single-threaded helper, not on this node's
        # MultiThreadedExecutor, where it cost a decision CPU time (vpg_perception.ros_helper_node).
        self.clock_helper = HelperNode(f"_{self.get_name()}_clock", self.context)
        self.clock_helper.carry_clock_of(self)
        self.clock_helper.start()

    def _serve_cell(self, cell: str) -> None:
        """The subscriptions, services and viewers of one cell ("": this node's own namespace)."""
        def name(documented: str) -> str:
            return cell_name(cell, documented) if cell else in_cell(documented)

        self.inputs.node.create_subscription(Heightmap, name("/vpg/heightmap"),
                                             lambda msg: self.heightmap_callback(msg, cell),
                                             QoSProfile(depth=HEIGHTMAP_DEPTH))
        self.inputs.node.create_subscription(TransitionMsg, name("/vpg/transitions"),
                                             lambda msg: self.transition_callback(msg, cell), 50)
        self.create_service(SelectAction, name("/vpg/select_action"),
                            lambda request, response: self.select_callback(request, response, cell),
                            qos_profile=QoSProfile(depth=SELECT_QUEUE_DEPTH, history=HistoryPolicy.KEEP_LAST,
                                                   reliability=ReliabilityPolicy.RELIABLE),
                            callback_group=ReentrantCallbackGroup())
        self.create_service(Trigger, name("/vpg/reset_weights"), self.reset_callback,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self.q_publishers[cell] = {Primitive.PUSH: self.create_publisher(Image, name("/vpg/q_maps/push"), 1),
                                   Primitive.GRASP: self.create_publisher(Image, name("/vpg/q_maps/grasp"), 1)}

    def publish_weights_version(self) -> None:
        if self.stop.is_set() or not self.context.ok():
            return  # shutting down: the last step's weights are in the final checkpoint
        self.weights_version_pub.publish(Int64(data=int(self.core.iteration)))

    def heightmap_callback(self, msg, cell: str = ""):
        try:
            data = msg_to_heightmap(msg)
            self.core.add_heightmap(data.stamp_ns, data.color, data.height, data.workspace, data.resolution,
                                    cell=cell)
        except (ValueError, TypeError) as error:
            self.get_logger().warning(f"heightmap rejected: {error}", throttle_duration_sec=5.0)

    def select_callback(self, request, response, cell: str = ""):
        if not self.select_slots.acquire(blocking=False):
            response.success = False
            response.message = (f"busy: {SELECT_IN_HAND} select_action requests are in hand (one decision at a "
                                "time); call again when one of yours is answered")
            return response
        try:
            return self._select(request, response, cell)
        finally:
            self.select_slots.release()

    def _select(self, request, response, cell: str):
        try:
            decision = self.core.decide(bool(request.explore), list(request.allowed_primitives),
                                        float(self.params["max_heightmap_age_s"]), cell)
        except PolicyUnavailable as error:
            response.success, response.message = False, str(error)
            return response
        except Exception as error:  # a bad request must never take the node down
            self.get_logger().error(f"select_action failed: {error!r}")
            response.success, response.message = False, f"policy error: {error}"
            return response
        c, hm = decision.choice, decision.heightmap
        a = response.action
        a.primitive, a.pixel_row, a.pixel_col, a.rotation_index = c.primitive, c.row, c.col, c.rotation
        a.angle, a.q_value, a.explored = c.angle_rad, c.q_value, c.explored
        a.grasp_depth = float(c.grasp_depth_m)
        a.heightmap_stamp.sec, a.heightmap_stamp.nanosec = divmod(hm.stamp_ns, 1_000_000_000)
        a.pose.header.frame_id, a.pose.header.stamp = ROBOT_FRAME, a.heightmap_stamp
        a.pose.pose.position.x, a.pose.pose.position.y, a.pose.pose.position.z = c.target.x_m, c.target.y_m, c.target.z_m
        o = a.pose.pose.orientation
        o.x, o.y, o.z, o.w = c.target.quaternion_xyzw
        response.success = True
        response.message = f"{'explored' if c.explored else 'greedy'} {Primitive(c.primitive).label}"
        response.best_push_q, response.best_grasp_q = c.best_push_q, c.best_grasp_q
        response.inference_ms = decision.inference_ms
        if self.params["publish_q_maps"]:
            for primitive, q in decision.q_maps.items():
                image = numpy_to_image(q_map_heat_image(q), "rgb8")
                image.header = a.pose.header
                self.q_publishers[cell][primitive].publish(image)
        return response

    def transition_callback(self, msg, cell: str = ""):
        if not self.params["training"]:
            return
        stamps = (stamp_to_ns(msg.heightmap_before_stamp), stamp_to_ns(msg.heightmap_after_stamp),
                  stamp_to_ns(msg.action.heightmap_stamp))
        # Held now, before the queue: the training thread may be seconds away from this sample.
        self.core.hold_for_transition(*stamps, cell=cell)
        try:
            # The sample is rebuilt in the training thread: its "after" heightmap may still be on its way.
            self.train_queue.put_nowait((cell, msg))
        except queue.Full:
            self.core.release_transition(*stamps, cell=cell)
            self.get_logger().warning("training queue full: transition dropped (training slower than acting)")

    def training_loop(self):
        while not self.stop.is_set():
            try:
                cell, msg = self.train_queue.get(timeout=0.2)
            except queue.Empty:
                continue
            try:
                transition = self.core.transition_from_stamps(
                    stamp_to_ns(msg.heightmap_before_stamp), stamp_to_ns(msg.heightmap_after_stamp),
                    msg.action.primitive, msg.action.pixel_row, msg.action.pixel_col, msg.action.rotation_index,
                    msg.reward, msg.grasp_success, msg.change_detected, wait_s=TRANSITION_WAIT_S, cell=cell,
                    decided_on_ns=stamp_to_ns(msg.action.heightmap_stamp))
            except (KeyError, ValueError) as error:
                self.get_logger().warning(f"transition not learned from: {error}")
                continue
            try:
                result = self.core.train(transition)
                self.publish_weights_version()
                self.get_logger().info(f"iteration {result.iteration}{f' ({cell})' if cell else ''}: label "
                                       f"{result.label:.3f}, loss {result.loss:.4f}, {result.step_ms:.0f} ms")
                interval = int(self.params["save_interval"])
                if self.params["checkpoint_dir"] and interval > 0 and result.iteration % interval == 0:
                    self.get_logger().info(f"saved {self.core.save()}")
            except Exception as error:  # one bad sample must not stop learning
                self.get_logger().error(f"training step failed: {error!r}")

    def reset_callback(self, request, response):
        refusal = reset_refusal(self.cells, self.params["training"])
        if refusal is not None:
            response.success, response.message = False, refusal
            self.get_logger().warning(f"/vpg/reset_weights {refusal}")
            return response
        try:
            response.message = self.core.reset_weights()
            response.success = True
        except Exception as error:
            response.success, response.message = False, f"reset failed: {error}"
        return response

    def destroy_node(self):
        self.stop.set()
        self.trainer_thread.join(timeout=5.0)
        self.clock_helper.close()
        self.inputs.close()
        if self.params["training"] and self.params["checkpoint_dir"] and self.core.iteration > 0:
            try:
                self.core.save()
            except OSError as error:
                self.get_logger().error(f"final checkpoint not saved: {error}")
        return super().destroy_node()


def parse_cells(value: str) -> list[str]:
    """``cells`` parameter -> the cells served: "" -> [""] (this node's own namespace), else the
    comma-separated ``cell_<k>`` names (each checked, no repeats)."""
    names = [c.strip().strip("/") for c in str(value).split(",") if c.strip()]
    if not names:
        return [""]
    for name in names:
        cell_namespace(name)
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"parameter cells names {', '.join(repeated)} more than once")
    return names


def main(args=None):
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = PolicyNode(args)
        except (CheckpointError, ValueError) as error:
            # A refused checkpoint or cell list is the caller's to fix: the reason, in one line, not a traceback.
            rclpy.logging.get_logger("policy_node").fatal(str(error))
            return 2
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
