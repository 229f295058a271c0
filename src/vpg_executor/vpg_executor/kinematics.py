"""UR forward and analytic inverse kinematics (standard UR DH) for any ``ur_type``, with the RG2 tool
offset and, when given, the robot's factory calibration.

Frames: ``base_link`` is the DH base frame, ``tool0`` is DH frame 6, and the tool centre point
(TCP, between the fingertips) is ``tool0`` translated by ``tool_length`` metres along tool0 +z.
Joint angles are radians, DH zeros; positions are metres in ``base_link``; rotations are 3x3.

The arm's table comes from a ``RobotModel`` (vpg_perception.ur_types: ``ur_type`` and
``ur_calibration_file`` of the shared cell parameters); the default is the nominal UR5.

The closed form follows Hawkins, "Analytic Inverse Kinematics for the Universal Robots UR-5/UR-10
Arms" (2013): up to 8 solutions (shoulder left/right x wrist up/down x elbow up/down); it holds for
every UR type (d2 = d3 = 0, a1 = a4..a6 = 0). ``solve`` wraps each into the joint limits, keeps
those whose FK reproduces the pose, and returns the one nearest the current joints. A calibrated
chain has no closed form: its solutions are the nominal ones refined by Newton steps on the
calibrated FK until FK reproduces the pose to 1e-12 m / rad.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from vpg_perception.ur_types import MAX_CALIBRATION_DEVIATION_M, RobotModel, model_for_cell, nominal_model

TWO_PI = 2.0 * math.pi
_NOMINAL_UR5 = nominal_model("ur5")
# Newton refinement on a calibrated chain: stop below this error (m and rad), give up after this many steps.
_REFINE_TOLERANCE = 1e-12
_REFINE_STEPS = 20
# How far (m) out of the nominal reach a calibrated target may lie and still get seeds: as far as
# a calibration may move tool0 (ur_types refuses files that move it more).
_SEED_SLACK = MAX_CALIBRATION_DEVIATION_M
# Seeds at a straight elbow (or a wrist clamped at its boundary) are bent this much (rad) first.
_SEED_BEND = 0.05


class IKError(ValueError):
    """A tool pose has no usable joint solution; the message says why."""


def top_down_rotation(yaw_rad: float) -> np.ndarray:
    """TCP rotation ``Rz(yaw) @ Rx(pi)``: tool x = (cos yaw, sin yaw, 0) is the jaw closing
    direction, tool z points down (-z of base_link)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


def rotation_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """3x3 rotation -> unit quaternion ``[qx, qy, qz, qw]`` (qw >= 0)."""
    m = rotation
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def rotation_angle_between(r1: np.ndarray, r2: np.ndarray) -> float:
    """Angle of ``r1^T r2`` in radians (0 when equal)."""
    # atan2 of the axis and trace parts stays accurate near 0, where acos of the trace does not.
    m = r1.T @ r2
    sin_part = 0.5 * math.sqrt((m[2, 1] - m[1, 2]) ** 2 + (m[0, 2] - m[2, 0]) ** 2 + (m[1, 0] - m[0, 1]) ** 2)
    return math.atan2(sin_part, (m[0, 0] + m[1, 1] + m[2, 2] - 1.0) / 2.0)


def _elbow_above_line(frames: np.ndarray) -> np.ndarray:
    """(N,) True where the elbow (frame 2 origin) lies above the line from the shoulder (frame 1
    origin) to the wrist (frame 3 origin), "above" meaning along world z made perpendicular to that
    line; a vertical line counts as above."""
    shoulder, elbow, wrist = frames[:, 0, :3, 3], frames[:, 1, :3, 3], frames[:, 2, :3, 3]
    line = wrist - shoulder
    line /= np.linalg.norm(line, axis=1, keepdims=True)
    up = np.array([0.0, 0.0, 1.0]) - line[:, 2:3] * line
    return np.einsum("ij,ij->i", elbow - shoulder, up) > -1e-9


@dataclasses.dataclass(frozen=True)
class URKinematics:
    """UR arm + RG2 kinematics.

    tool_length_m: TCP offset along tool0 +z, metres.
    position_limits_rad: symmetric +- limit per joint (joint i must lie in [-l_i, l_i]).
    model: the arm (ur_type, optional calibration); ``for_cell`` takes it from the cell config.
    """

    tool_length_m: float = 0.215
    position_limits_rad: tuple[float, ...] = (TWO_PI, TWO_PI, math.pi, TWO_PI, TWO_PI, TWO_PI)
    # When set, solutions that put the elbow or a wrist frame below this z (m) are discarded:
    # nearest-joints alone can pick an elbow-down arm that drives its upper arm into the table.
    min_link_z_m: float | None = None
    # Keep only elbow-up solutions (elbow above the shoulder-wrist line), the posture for reaching
    # down onto a table; the nearest-joints choice alone can pick an elbow-down or reach-back arm
    # whose straight-line motions run into the table or switch branch half way.
    elbow_up: bool = False
    model: RobotModel = _NOMINAL_UR5

    def __post_init__(self):
        t = self.model.ur_type
        object.__setattr__(self, "_d", np.array(t.d))
        object.__setattr__(self, "_a", np.array(t.a))
        object.__setattr__(self, "_ca", np.cos(t.alpha))
        object.__setattr__(self, "_sa", np.sin(t.alpha))
        object.__setattr__(self, "_gh", self.model.joint_transforms() if self.model.calibrated else None)

    @classmethod
    def for_cell(cls, cell, position_limits_rad: Sequence[float], min_link_z_m: float | None = None,
                 elbow_up: bool = False, model: RobotModel | None = None) -> "URKinematics":
        """The kinematics of a CellConfig's arm (its ur_type and ur_calibration_file, loaded here
        unless ``model`` is given) with its tool length."""
        return cls(cell.tool_length, tuple(position_limits_rad), min_link_z_m, elbow_up,
                   model if model is not None else model_for_cell(cell))

    def forward_tool0(self, q: Sequence[float]) -> np.ndarray:
        """4x4 pose of tool0 in base_link for joints ``q`` (6, rad)."""
        return self.forward_tool0_batch(np.asarray(q, dtype=float))[0]

    def forward(self, q: Sequence[float]) -> np.ndarray:
        """4x4 pose of the TCP in base_link."""
        t = self.forward_tool0(q)
        t[:3, 3] = t[:3, 3] + self.tool_length_m * t[:3, 2]
        return t

    def tcp_position(self, q: Sequence[float]) -> np.ndarray:
        return self.forward(q)[:3, 3]

    def forward_tool0_batch(self, q: np.ndarray) -> np.ndarray:
        """(N, 4, 4) tool0 poses for joints ``q`` (N, 6), rad."""
        return self.frames_batch(q)[:, 5]

    def frames_batch(self, q: np.ndarray) -> np.ndarray:
        """(N, 6, 4, 4) poses of DH frames 1..6 (frame 6 = tool0) for joints ``q`` (N, 6). With a
        calibration, frame i is the calibrated joint i's frame times the nominal Tz Tx Rx part (near DH
        frame i; exactly tool0 for i = 6)."""
        q = np.asarray(q, dtype=float).reshape(-1, 6)
        ct, st = np.cos(q), np.sin(q)
        if self._gh is not None:
            return self._chain_frames(ct, st)[1]
        # All 6 DH transforms of every row built in one go (numpy call overhead dominates here).
        ca, sa, a, d = self._ca, self._sa, self._a, self._d
        links = np.zeros(q.shape + (4, 4))
        links[..., 0, 0], links[..., 0, 1], links[..., 0, 2], links[..., 0, 3] = ct, -st * ca, st * sa, a * ct
        links[..., 1, 0], links[..., 1, 1], links[..., 1, 2], links[..., 1, 3] = st, ct * ca, -ct * sa, a * st
        links[..., 2, 1], links[..., 2, 2], links[..., 2, 3] = sa, ca, d
        links[..., 3, 3] = 1.0
        frames = np.empty_like(links)
        frames[:, 0] = links[:, 0]
        for i in range(1, 6):
            frames[:, i] = frames[:, i - 1] @ links[:, i]
        return frames

    def _chain_frames(self, ct: np.ndarray, st: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Calibrated chain: (before, frames), each (N, 6, 4, 4): joint i's frame before it turns
        (its axis is that frame's z) and frame i, for joint cosines/sines (N, 6)."""
        g, h = self._gh
        rz = np.zeros(ct.shape + (4, 4))
        rz[..., 0, 0], rz[..., 0, 1], rz[..., 1, 0], rz[..., 1, 1] = ct, -st, st, ct
        rz[..., 2, 2] = rz[..., 3, 3] = 1.0
        before, frames = np.empty_like(rz), np.empty_like(rz)
        previous = np.broadcast_to(np.eye(4), (ct.shape[0], 4, 4))
        for i in range(6):
            before[:, i] = previous @ g[i]
            frames[:, i] = before[:, i] @ rz[:, i] @ h[i]
            previous = frames[:, i]
        return before, frames

    def _refine(self, q: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Newton steps on the calibrated FK from seeds ``q`` (K, 6) towards the tool0 pose
        ``target``; returns the rows that converged (<= K, 6)."""
        q = np.array(q, dtype=float)
        p_target, r_target = target[:3, 3], target[:3, :3]
        converged = np.zeros(len(q), dtype=bool)
        for _ in range(_REFINE_STEPS):
            before, frames = self._chain_frames(np.cos(q), np.sin(q))
            tool = frames[:, 5]
            dp = p_target - tool[:, :3, 3]
            # Small-angle rotation error: 1/2 sum_k r_k x t_k (zero exactly when the rotations agree).
            dw = 0.5 * np.cross(tool[:, :3, :3], r_target[None], axisa=1, axisb=1).sum(axis=1)
            error = np.concatenate([dp, dw], axis=1)
            converged = np.abs(error).max(axis=1) <= _REFINE_TOLERANCE
            if converged.all():
                break
            axes, origins = before[:, :, :3, 2], before[:, :, :3, 3]
            jacobian = np.concatenate([np.cross(axes, tool[:, None, :3, 3] - origins), axes], axis=2).transpose(0, 2, 1)
            # Damped least squares: a near-singular wrist (sin q5 ~ 0) must not throw the step away.
            jjt = jacobian @ jacobian.transpose(0, 2, 1) + 1e-12 * np.eye(6)
            step = (jacobian.transpose(0, 2, 1) @ np.linalg.solve(jjt, error[..., None]))[..., 0]
            q = q + np.where(converged[:, None], 0.0, step)
        return q[converged]

    def all_solutions_tool0(self, target: np.ndarray) -> np.ndarray:
        """Every IK solution (K <= 8, 6) in (-pi, pi] for a tool0 pose (4x4); raises IKError when
        there is none. Nominal: the closed form. Calibrated: its solutions for the nominal arm,
        refined on the calibrated chain (those that do not converge are dropped)."""
        if self._gh is None:
            return self._analytic_solutions(target)
        # A calibrated arm reaches a few millimetres beyond (or short of) the nominal one: seeds at
        # the nominal boundary (straight elbow, wrist over the base axis) are refined like the others.
        solutions = self._analytic_solutions(target, slack=_SEED_SLACK)
        refined = self._refine(solutions, target)
        if len(refined) == 0:
            raise IKError(f"tool0 target {np.round(target[:3, 3], 4).tolist()}: none of the {len(solutions)} nominal "
                          f"solutions converges on the calibrated {self.model.name} chain (at a joint limit or "
                          "singularity); choose another pose")
        return np.arctan2(np.sin(refined), np.cos(refined))

    def _analytic_solutions(self, target: np.ndarray, slack: float = 0.0) -> np.ndarray:
        """The closed form on the nominal table. Plain float arithmetic: for 8 small branches it
        beats numpy's per-call overhead several times over. ``slack`` (> 0 only for seeds): targets
        this far (m) out of reach are solved at the reach boundary."""
        t = self.model.ur_type
        d1, _, _, d4, d5, d6 = t.d
        a2, a3 = t.a[1], t.a[2]
        (r00, r01, r02, px), (r10, r11, r12, py), (r20, r21, r22, pz) = target[:3].tolist()
        wx, wy = px - d6 * r02, py - d6 * r12
        radius = math.hypot(wx, wy)
        if slack and abs(d4) - slack <= radius < abs(d4):
            radius = abs(d4)
        if radius < abs(d4):
            raise IKError(f"wrist centre ({wx:.4f}, {wy:.4f}) lies within {d4} m of the base z axis "
                          "(the shoulder cannot reach it); move the target away from the base axis")
        psi = math.atan2(wy, wx)
        phi = math.acos(d4 / radius)
        solutions: list[list[float]] = []
        wrist_reachable, shortest_reach = False, None
        for theta1 in (psi + phi + math.pi / 2, psi - phi + math.pi / 2):
            s1, c1 = math.sin(theta1), math.cos(theta1)
            cos5 = (px * s1 - py * c1 - d4) / d6
            if abs(cos5) > 1.0 + 1e-9 + slack / abs(d6):
                continue
            wrist_reachable = True
            acos5 = math.acos(max(-1.0, min(1.0, cos5)))
            if slack and abs(cos5) > 1.0:
                acos5 = min(max(acos5, _SEED_BEND), math.pi - _SEED_BEND)
            for theta5 in (acos5, -acos5):
                s5, c5 = math.sin(theta5), math.cos(theta5)
                # At the wrist singularity (sin theta5 = 0) theta6 is free: keep 0.
                theta6 = 0.0 if abs(s5) < 1e-9 else math.atan2((-r01 * s1 + r11 * c1) / s5, (r00 * s1 - r10 * c1) / s5)
                s6, c6 = math.sin(theta6), math.cos(theta6)
                # R46 = R45 Rz(theta6) and p46 of DH frames 4 -> 6, written out.
                m = ((c5 * c6, -c5 * s6, -s5), (s5 * c6, -s5 * s6, c5), (-s6, -c6, 0.0))
                p46 = (-d6 * s5, d6 * c5, d5)
                # Frame 4 in base: R04 = R06 R46^T, p04 = p06 - R04 p46.
                r04 = [[r00 * m[k][0] + r01 * m[k][1] + r02 * m[k][2] for k in range(3)],
                       [r10 * m[k][0] + r11 * m[k][1] + r12 * m[k][2] for k in range(3)],
                       [r20 * m[k][0] + r21 * m[k][1] + r22 * m[k][2] for k in range(3)]]
                x4 = px - (r04[0][0] * p46[0] + r04[0][1] * p46[1] + r04[0][2] * p46[2])
                y4 = py - (r04[1][0] * p46[0] + r04[1][1] * p46[1] + r04[1][2] * p46[2])
                z4 = pz - (r04[2][0] * p46[0] + r04[2][1] * p46[1] + r04[2][2] * p46[2]) - d1
                # Into frame 1 (R01 = [[c1, 0, s1], [s1, 0, -c1], [0, 1, 0]]): joints 2-4 are
                # parallel to z1, so the shoulder-elbow-wrist chain is planar in x1-y1.
                p14x, p14y = c1 * x4 + s1 * y4, z4
                reach = math.hypot(p14x, p14y)
                cos3 = (reach * reach - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
                if abs(cos3) > 1.0 + 1e-9 and not (slack and abs(abs(a2) - abs(a3)) - slack <= reach
                                                   <= abs(a2) + abs(a3) + slack):
                    shortest_reach = reach if shortest_reach is None else min(shortest_reach, reach)
                    continue
                # First column of R14 = R01^T R04[:, 0] gives theta2 + theta3 + theta4.
                theta234 = math.atan2(r04[2][0], c1 * r04[0][0] + s1 * r04[1][0])
                acos3 = math.acos(max(-1.0, min(1.0, cos3)))
                if slack and acos3 < _SEED_BEND:
                    acos3 = _SEED_BEND  # off the straight elbow, where Newton has no direction to go
                for theta3 in (acos3, -acos3):
                    theta2 = math.atan2(p14y, p14x) - math.atan2(a3 * math.sin(theta3), a2 + a3 * math.cos(theta3))
                    solutions.append([theta1, theta2, theta3, theta234 - theta2 - theta3, theta5, theta6])
        if not solutions:
            if not wrist_reachable:
                raise IKError(f"tool0 target ({px:.4f}, {py:.4f}, {pz:.4f}) with this orientation is out of the "
                              "wrist's reach; move the target or change its orientation")
            raise IKError(f"tool0 target ({px:.4f}, {py:.4f}, {pz:.4f}) is out of reach: shoulder-to-wrist distance "
                          f"{shortest_reach:.3f} m exceeds the arm's {abs(a2) + abs(a3):.3f} m; move the target "
                          "closer to the base")
        q = np.array(solutions)
        return np.arctan2(np.sin(q), np.cos(q))

    def tool0_from_tcp(self, position: Sequence[float], rotation: np.ndarray) -> np.ndarray:
        """4x4 tool0 pose that puts the TCP at ``position`` (m) with ``rotation`` (3x3)."""
        t = np.eye(4)
        t[:3, :3] = rotation
        t[:3, 3] = np.asarray(position, dtype=float) - self.tool_length_m * rotation[:, 2]
        return t

    def _wrap_near(self, solutions: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each solution (K, 6), the 2 pi-equivalent nearest ``reference`` joint by joint, moved
        inside the limits where one exists; returns (wrapped (K, 6), inside_limits (K,))."""
        limits = np.asarray(self.position_limits_rad, dtype=float)
        wrapped = solutions + TWO_PI * np.round((reference - solutions) / TWO_PI)
        wrapped = np.where(wrapped > limits + 1e-9, wrapped - TWO_PI, wrapped)
        wrapped = np.where(wrapped < -limits - 1e-9, wrapped + TWO_PI, wrapped)
        inside = np.all(np.abs(wrapped) <= limits + 1e-9, axis=1)
        return wrapped, inside

    def solve(self, position: Sequence[float], rotation: np.ndarray, current_q: Sequence[float]) -> np.ndarray:
        """Joints (6, rad) that put the TCP at ``position`` (m, base_link) with ``rotation``, nearest
        ``current_q`` (largest single-joint change smallest). Raises IKError with the reason when
        the pose is unreachable or every solution breaks a joint limit."""
        target = self.tool0_from_tcp(position, rotation)
        reference = np.asarray(current_q, dtype=float)
        raw = self.all_solutions_tool0(target)
        wrapped, inside = self._wrap_near(raw, reference)
        frames = self.frames_batch(wrapped)
        check = frames[:, 5]
        exact = (np.abs(check[:, :3, 3] - target[:3, 3]).max(axis=1) <= 1e-6) & \
                (np.abs(check[:, :3, :3] - target[:3, :3]).reshape(-1, 9).max(axis=1) <= 1e-6)
        clear = np.ones(len(raw), dtype=bool)
        if self.min_link_z_m is not None:
            # Frames 2..5: elbow, wrist 1, wrist 2, wrist 3 origins.
            clear = frames[:, 1:5, 2, 3].min(axis=1) >= self.min_link_z_m
        if self.elbow_up:
            clear &= _elbow_above_line(frames)
        usable = inside & exact & clear
        if not usable.any():
            raise IKError(f"TCP target {np.round(position, 4).tolist()}: {len(raw)} IK solutions, "
                          f"{int((~inside).sum())} outside the joint limits, {int((~exact).sum())} not verified "
                          f"by FK, {int((~clear).sum())} elbow-down or with a link below z={self.min_link_z_m}; "
                          "choose another pose")
        candidates = wrapped[usable]
        delta = np.abs(candidates - reference)
        cost = delta.max(axis=1) + 1e-3 * delta.sum(axis=1)
        return candidates[int(np.argmin(cost))]

    def solve_top_down(self, position: Sequence[float], yaw_rad: float, current_q: Sequence[float]) -> np.ndarray:
        """``solve`` for a top-down tool with yaw ``yaw_rad`` (see top_down_rotation). A top-down
        gripper is symmetric under a half turn, so yaw and yaw + pi are both tried and the
        solution nearer ``current_q`` wins (the wrist never spins needlessly)."""
        best, best_cost, errors = None, None, []
        for yaw in (yaw_rad, yaw_rad + math.pi):
            try:
                q = self.solve(position, top_down_rotation(yaw), current_q)
            except IKError as error:
                errors.append(str(error))
                continue
            delta = np.abs(q - np.asarray(current_q, dtype=float))
            cost = (delta.max(), delta.sum())
            if best_cost is None or cost < best_cost:
                best, best_cost = q, cost
        if best is None:
            raise IKError(errors[0])
        return best


# The name every caller used when only the UR5 existed; the same class (default model: nominal UR5).
UR5Kinematics = URKinematics
