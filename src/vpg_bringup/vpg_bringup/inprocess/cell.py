"""The simulated cell in one process: the graph's libraries wired together without ROS.

What each node does per step, called directly: ``vpg_sim_bridge.cell.SimCell`` (sim_node),
``vpg_perception.heightmap.compute_heightmap`` on the rendered RGB-D frame (heightmap_node), and
``vpg_executor.step.execute_step`` on an ``Arm`` over a ``SimCellBackend`` (executor_node calls the
same function). Simulated time only advances while something moves, so a step costs the physics,
two renders and the arithmetic. It is an ``episode.Cell``.

Heightmaps follow docs/design.md's grid; positions are metres in base_link; stamps nanoseconds of
simulated time.
"""
from __future__ import annotations

import logging

import numpy as np

from vpg_perception.cell_config import CellConfig, find_config_dir, load_cell_config, read_node_parameters
from vpg_perception.heightmap import HeightmapData, compute_heightmap, depth_mm_to_m
from vpg_perception.task import Primitive

from vpg_bringup.episode import Decision, EpisodeStep

LOG = logging.getLogger(__name__)


def executor_config():
    """ExecutorConfig from config/sim_cell.yaml (shared + ``executor_node`` sections), as the node sees it."""
    from vpg_executor.config import ExecutorConfig, executor_parameters
    return ExecutorConfig.from_parameters(executor_parameters(find_config_dir()))


def request_of(decision: Decision):
    """The executor's request for an agent's decision: the cell centre, unless the decision carries
    ``xy_m`` (a tool target in base_link, as a caller's pose gives one; forced primitives use it)."""
    from vpg_executor.step import PrimitiveRequest
    xy_m = getattr(decision, "xy_m", None)
    return PrimitiveRequest(Primitive.parse(decision.primitive), int(decision.row), int(decision.col),
                            int(decision.rotation), float(decision.angle_rad),
                            float(getattr(decision, "grasp_depth_m", 0.0)),
                            xy_m=None if xy_m is None else (float(xy_m[0]), float(xy_m[1])))


class InProcessCell:
    """SimCell + heightmaps + primitives + rewards; ``reset``, ``observe``, ``step``.

    ``time_step_s``: physics step (default: sim_node's ``time_step_s`` from config/sim_cell.yaml).
    ``restart_clock``: every reset starts simulated time at 0 again, so a run depends only on its
    seed, not on the runs before it in this process (testing); training keeps one clock.
    ``record_trace``: each step carries its trace (``EpisodeStep.trace``: wrench, ground-truth
    contacts and phase per control period) for recordings; off by default, it costs time.
    ``physics``: the simulator's ``PhysicsSettings`` (default: sim_node's), for experiments on the
    cell itself (scripts/corner_pinch_window.py).
    """

    def __init__(self, config: CellConfig | None = None, time_step_s: float | None = None,
                 restart_clock: bool = False, record_trace: bool = False, physics=None):
        from vpg_executor.sim_motion import SimCellBackend
        from vpg_sim_bridge.cell import PhysicsSettings, SimCell

        path = find_config_dir() / "sim_cell.yaml"
        self.config = config or load_cell_config(path)
        sim_params = read_node_parameters(path, "sim_node")
        if time_step_s is None:
            time_step_s = float(sim_params.get("time_step_s", 1.0 / 240.0))
        self.executor = executor_config()
        self.sim = SimCell(self.config, time_step_s=time_step_s, physics=physics or PhysicsSettings(),
                           shared_params=read_node_parameters(path))
        self.backend = SimCellBackend(self.sim, self.executor, on_sample=self._on_sample)
        self._latest: HeightmapData | None = None
        self.restart_clock = restart_clock
        self.record_trace = record_trace
        self._trace: list | None = None
        self._phase = ("", 0)

    def _on_phase(self, primitive: int, phase: str) -> None:
        self._phase = (phase, int(primitive))
        if self._trace is not None:
            self._record(self.sim.sim_time_s, self.backend.wrench())

    def _on_sample(self, time_s: float, wrench: np.ndarray) -> None:
        if self._trace is not None:
            self._record(time_s, wrench)

    def _record(self, time_s: float, wrench: np.ndarray) -> None:
        from vpg_bringup.inprocess.trace import TraceSample
        phase, primitive = self._phase
        self._trace.append(TraceSample(time_ns=int(round(time_s * 1e9)), primitive=primitive, phase=phase,
                                       wrench=np.asarray(wrench, dtype=float), contacts=self.sim.contacts()))

    def close(self) -> None:
        self.sim.close()

    def __enter__(self) -> "InProcessCell":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def reset(self, num_objects: int = 10, test_case: str = "", seed: int = 0) -> int:
        """New scene (seeded random drop, or a test-case file); returns the objects in the workspace."""
        count = self.sim.reset_scene(num_objects, test_case or None, seed, restart_clock=self.restart_clock)
        self._latest = None
        return count

    def objects_left(self) -> int:
        return self.sim.objects_in_workspace()

    def observe(self) -> HeightmapData:
        """Render the camera now and project it (heightmap_node's job); cached until the next step."""
        if self._latest is None:
            from vpg_sim_bridge.camera import depth_to_millimetres
            color, depth = self.sim.render_camera()
            # The graph's camera publishes 16UC1 millimetres (as a RealSense does): quantise the same way.
            depth = depth_mm_to_m(depth_to_millimetres(depth))
            if self.config.depth_scale != 1.0:  # the calibrated correction heightmap_node applies
                depth = depth * np.float32(self.config.depth_scale)
            cam = self.config.camera
            color_hm, height_hm = compute_heightmap(color, depth, cam.intrinsics, cam.pose_matrix,
                                                    self.config.workspace, self.config.heightmap_resolution)
            self._latest = HeightmapData(color_hm, height_hm, self.config.heightmap_resolution,
                                         self.config.workspace, int(round(self.sim.sim_time_s * 1e9)))
        return self._latest

    def step(self, decision: Decision) -> EpisodeStep:
        """Run ``decision`` on the arm, observe the scene after it and score it (executor rules)."""
        from vpg_executor.motion import Arm
        from vpg_executor.step import execute_step

        before = self.observe()
        request = request_of(decision)
        self._trace = [] if self.record_trace else None

        def observe_after() -> HeightmapData:
            self._latest = None
            return self.observe()

        arm = Arm(self.backend, self.config, self.executor,
                  on_phase=lambda phase: self._on_phase(request.primitive, phase))
        result = execute_step(arm, self.config, self.executor, request, before, observe_after)
        trace, self._trace = self._trace, None
        if trace is not None:
            self._phase = ("done" if result.ok else "failed", int(request.primitive))
            self._trace = trace
            self._record(self.sim.sim_time_s, self.backend.wrench())
            self._trace = None
        if not result.ok:
            if not result.recovered:
                LOG.error("teleporting the arm home: it could not get there after a failure")
                self.sim.set_joint_positions_now(self.executor.home)
            # A failed primitive reports no grasp and no change (as the executor's action result),
            # but the scene after it is observed: the arm may have moved objects.
            result.after = observe_after()
        return EpisodeStep(result.request.primitive, result.grasp_success, result.change_detected, result.reward,
                           self.objects_left(), result.ok, result.message, result.gripper_width_m, result.before,
                           result.after, result.score, trace)
