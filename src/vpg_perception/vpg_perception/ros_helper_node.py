"""A helper node spun on a thread of its own, beside the node it serves: the wrench and robot status
of the executor, its bag recorder, sim_node's controller stand-ins. Its callbacks then never wait
behind the main node's (a guard stop, a recorder keeping up with 125 Hz).

The helper runs on the owner's context, so it takes the process's remaps (a cell's namespace) and
parameter files, except ``use_sim_time``: it is off unless the helper carries its owner's clock.
Under ``use_sim_time`` every node subscribes to /clock (100 Hz in the sim cell); on the FJT
stand-in's MultiThreadedExecutor that stream alone held 79 % of sim_node's Python time, with
sim_node at 90-100 % of a core (py-spy; docs/benchmarks.md, "Decision latency").
"""
from __future__ import annotations

import threading

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.time_source import CLOCK_TOPIC, USE_SIM_TIME_NAME, TimeSource


class HelperNode:
    """``node``: created on ``context`` as ``name``; ``threads`` > 1 gives it a MultiThreadedExecutor
    (callbacks that block, such as an action server's execute), else a SingleThreadedExecutor.
    ``start`` spins it, once its entities exist; ``close`` stops the thread and destroys the node
    (call it before the context shuts down)."""

    def __init__(self, name: str, context, threads: int = 1, sim_time: bool = False):
        self.node = rclpy.create_node(name, context=context, start_parameter_services=False,
                                      parameter_overrides=[Parameter("use_sim_time", value=bool(sim_time))])
        self.executor = (MultiThreadedExecutor(num_threads=threads, context=context) if threads > 1
                         else SingleThreadedExecutor(context=context))
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name=name.lstrip("_"), daemon=True)

    def carry_clock_of(self, owner) -> None:
        """Drive ``owner``'s ROS clock from a /clock subscription on this helper, and drop the one
        ``owner`` made for itself under ``use_sim_time`` (nothing changes when it is off).

        On rclpy 7.1's MultiThreadedExecutor a 100 Hz /clock kept executor_node at a full core
        (99-101 %; 22-25 % with /clock at 20 Hz); on a SingleThreadedExecutor the same stream costs a
        few per cent. The owner's clock still reads sim time; only the thread that feeds it changes."""
        if not owner.get_parameter(USE_SIM_TIME_NAME).value:
            return
        self._clock_source = TimeSource(node=self.node)
        self._clock_source.ros_time_is_active = True
        self._clock_source.attach_clock(owner.get_clock())
        clock_topic = owner.resolve_topic_name(CLOCK_TOPIC)  # /cell_<k>/clock in a cell (-r /clock:=clock)
        for subscription in list(owner.subscriptions):
            if subscription.topic_name == clock_topic:
                owner.destroy_subscription(subscription)

    def start(self) -> "HelperNode":
        self._thread.start()
        return self

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except (ExternalShutdownException, KeyboardInterrupt):
            pass

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop spinning (entities such as an action server can then be destroyed safely)."""
        self.executor.shutdown(timeout_sec=timeout_s)
        if self._thread.is_alive():
            self._thread.join(timeout=timeout_s)

    def close(self, timeout_s: float = 2.0) -> None:
        self.stop(timeout_s)
        self.node.destroy_node()
