"""The camera's own PyBullet world: a visual-only mirror of the cell, rendered from a snapshot.

Why a mirror: a 640x480 ER_TINY_RENDERER frame costs 0.1-0.45 s of CPU (more with the arm close
to the camera), far longer than a physics step. Rendering a copy of the poses in a second client
lets the sim node step physics while a frame renders on another thread (PyBullet is not
thread-safe per client, and two clients never share state), so rendering never holds up the
physics or the trajectory timing. In-process callers render the same mirror synchronously.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pybullet

from vpg_perception.cell_config import CameraModel
from vpg_sim_bridge import camera as camera_model
from vpg_sim_bridge.bullet_connect import direct_client
from vpg_sim_bridge.camera import RenderSettings

# Largest change of any joint (rad) or object pose value (m, quaternion) for which a frame is reused.
FRAME_REUSE_TOLERANCE = 5e-4


@dataclasses.dataclass(frozen=True)
class MirrorObject:
    """A block as the camera sees it: visual mesh file and colour (RGB 0..1)."""

    visual_path: str
    color_rgb: tuple[float, float, float]


@dataclasses.dataclass(frozen=True)
class VisualSnapshot:
    """Everything a frame depends on at one instant; ``scene_id`` changes when bodies are added/removed."""

    scene_id: tuple[int, int]
    urdf_path: str
    table_half_extents: tuple[float, float, float]
    table_centre: tuple[float, float, float]
    objects: tuple[MirrorObject, ...]
    robot_joint_positions: np.ndarray  # (J,), every robot joint in URDF joint-index order, rad / m
    object_poses: np.ndarray  # (K, 7): x y z qx qy qz qw per object, metres

    def state_vector(self) -> np.ndarray:
        return np.concatenate([self.robot_joint_positions, self.object_poses.reshape(-1)])


class MirrorRenderer:
    """Renders VisualSnapshots of a cell from its camera; reuses the last frame when nothing moved."""

    def __init__(self, camera: CameraModel, settings: RenderSettings = RenderSettings()):
        self.camera = camera
        self.settings = settings
        self._view = camera_model.view_matrix(camera)
        self._projection = camera_model.projection_matrix(camera, settings)
        self._p = direct_client()
        self._scene_id = None
        self._robot = -1
        self._bodies: list[int] = []
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.renders = 0

    def _rebuild(self, snap: VisualSnapshot) -> None:
        p = self._p
        p.resetSimulation()
        p.createMultiBody(0, -1, p.createVisualShape(p.GEOM_BOX, halfExtents=list(snap.table_half_extents),
                                                     rgbaColor=[0.55, 0.55, 0.55, 1]),
                          basePosition=list(snap.table_centre))
        self._robot = p.loadURDF(snap.urdf_path, [0, 0, 0], [0, 0, 0, 1], useFixedBase=True)
        shapes: dict[str, int] = {}
        self._bodies = []
        for obj in snap.objects:
            if obj.visual_path not in shapes:
                shapes[obj.visual_path] = p.createVisualShape(p.GEOM_MESH, fileName=obj.visual_path)
            body = p.createMultiBody(0, -1, shapes[obj.visual_path])
            p.changeVisualShape(body, -1, rgbaColor=[*obj.color_rgb, 1.0])
            self._bodies.append(body)
        self._scene_id = snap.scene_id
        self._last = None

    def render(self, snap: VisualSnapshot) -> tuple[np.ndarray, np.ndarray]:
        """Colour (H, W, 3) uint8 RGB and metric z depth (H, W) float32 m (0 = no return).

        When nothing moved by more than FRAME_REUSE_TOLERANCE (0.5 mm, 5e-4 rad) since the last
        rendered frame, that frame is returned again (copies): the simulated camera has no noise, and
        resting piles creep by ~1 mm/s, which would otherwise force a render every frame.
        """
        if snap.scene_id != self._scene_id:
            self._rebuild(snap)
        state = snap.state_vector()
        if self._last is not None and np.abs(self._last[0] - state).max() < FRAME_REUSE_TOLERANCE:
            return self._last[1].copy(), self._last[2].copy()
        p = self._p
        for joint, value in enumerate(snap.robot_joint_positions):
            p.resetJointState(self._robot, joint, float(value))
        for body, pose in zip(self._bodies, snap.object_poses):
            p.resetBasePositionAndOrientation(body, pose[:3].tolist(), pose[3:].tolist())
        cam = self.camera
        _, _, rgba, depth, _ = p.getCameraImage(
            cam.width, cam.height, self._view, self._projection, shadow=0,
            renderer=pybullet.ER_TINY_RENDERER, flags=pybullet.ER_NO_SEGMENTATION_MASK)
        rgb = np.ascontiguousarray(np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)[:, :, :3])
        depth_m = camera_model.linearize_depth(np.asarray(depth, dtype=np.float32).reshape(cam.height, cam.width),
                                               self.settings)
        self._last = (state, rgb, depth_m)
        self.renders += 1
        return rgb.copy(), depth_m.copy()

    def close(self) -> None:
        try:
            self._p.disconnect()
        except pybullet.error:
            pass


def _render_worker(conn, camera: CameraModel, settings: RenderSettings) -> None:
    # Ctrl-C reaches the whole process group; the parent decides when this worker ends.
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    renderer = MirrorRenderer(camera, settings)
    try:
        while True:
            try:
                snapshot = conn.recv()
            except EOFError:  # the parent went away
                return
            if snapshot is None:
                return
            conn.send(renderer.render(snapshot))
    finally:
        renderer.close()


class RenderProcess:
    """A MirrorRenderer in a child process: PyBullet holds the GIL while it renders, so a render
    thread would still stop the physics thread; a process renders on another core instead.

    ``render`` blocks the calling thread (not the GIL) until the frame is back.
    """

    def __init__(self, camera: CameraModel, settings: RenderSettings = RenderSettings()):
        import multiprocessing

        context = multiprocessing.get_context("spawn")  # never fork a process that runs DDS threads
        self._conn, child = context.Pipe()
        self._process = context.Process(target=_render_worker, args=(child, camera, settings), daemon=True,
                                        name="vpg_sim_camera")
        self._process.start()
        child.close()

    def render(self, snapshot: VisualSnapshot) -> tuple[np.ndarray, np.ndarray]:
        if not self._process.is_alive():
            raise RuntimeError(f"the camera render process exited (code {self._process.exitcode})")
        self._conn.send(snapshot)
        return self._conn.recv()

    def close(self, timeout_s: float = 2.0) -> None:
        try:
            self._conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        self._process.join(timeout_s)
        if self._process.is_alive():
            self._process.terminate()
        self._conn.close()
