"""Where the PR2's right gripper can take the held object: inverse kinematics with pybullet.

The arm is :mod:`planit.render.pr2_arm` (seven revolute joints, real PR2 link
lengths and limits, shoulder 0.94 m up). Inverse kinematics runs in the
robot's base frame in one pybullet DIRECT client per process:
``calculateInverseKinematics`` with the joint limits (its null-space form,
pulled towards the seed), a few rounds from the current angles, the answer
clipped to the limits and checked by forward kinematics. A point counts as
reached within :data:`POSITION_TOL_M`; a few hand-picked seeds, then fixed
random ones, are tried before giving up.

Conventions (also in docs/rendering.md):

- A held-object position is the point between the gripper's fingertips
  (the tool point), where the object is grasped.
- The held object's axis is fixed in the gripper: a glass (or cup, mug,
  bottle) stands along the gripper's z (grasped from the side, fingers
  closing across it), anything else (a knife's blade) points out of the
  fingers along the gripper's x. The rotation about the axis is free: a few
  are tried, the first whose axis error is within :data:`AXIS_TOL_RAD` wins.
  Where no orientation brings the axis there, the position still counts and
  the axis error is reported.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pybullet

from planit.manipulation.spec import HeldObject, HeldPath, ManipulationScene, RobotPose
from planit.render.pr2_arm import (
    JOINT_NAMES,
    LOWER,
    REST_ANGLES,
    SHOULDER_M,
    TOOL_LINK,
    UPPER,
    pr2_arm_urdf_path,
    tool_pose,
)
from planit.render.shapes import quaternion_from_matrix

FloatArray = np.ndarray

#: A point is reached when forward kinematics puts the tool point this close, m.
POSITION_TOL_M = 0.005
#: The held object's axis is matched when within this angle, rad (3 degrees).
AXIS_TOL_RAD = 0.05
#: IK rounds per attempt (each restarts pybullet's solver from the last answer), and its
#: iterations per round.
ROUNDS = 6
ITERATIONS = 100
#: Held kinds that stand along the gripper's z; the rest point along its x.
UPRIGHT_KINDS = frozenset({"glass", "cup", "mug", "bottle"})
#: Extra seeds tried when the first fails: forearm turned over with the wrist bent down
#: (the usual carrying pose), elbow out, forearm half turned, arm swung out.
SEEDS = (
    REST_ANGLES,
    np.array([0.0, 0.4, 0.0, -1.9, math.pi - 0.01, -1.5, 0.0]),
    np.array([-0.5, 0.3, -1.5, -1.2, 0.0, -0.8, 0.0]),
    np.array([0.0, 0.5, 0.0, -1.5, math.pi / 2, -1.0, 0.0]),
    np.array([-1.2, 0.6, -0.5, -0.8, 0.0, -0.5, 0.0]),
)
#: Then these, fixed random seeds inside the limits (the same in every process).
RANDOM_SEEDS = tuple(np.random.default_rng(0).uniform(LOWER, UPPER, size=(16, len(LOWER))))
#: Farther than this from the shoulder no configuration reaches: upper arm, forearm, wrist
#: and gripper laid out straight, plus a centimetre (m).
ARM_SPAN_M = 0.1 + 0.4 + 0.321 + 0.18 + 0.01
#: Turns about the held object's axis tried in order (radians).
ROLLS = (0.0, math.pi / 4, -math.pi / 4, math.pi / 2, -math.pi / 2, math.pi)


class UnreachableError(ValueError):
    """Some waypoints of a held-object path are out of the arm's reach."""

    def __init__(self, waypoints: list[int], errors: list[float]) -> None:
        self.waypoints = waypoints
        self.errors = errors
        shown = ", ".join(
            f"{i} ({e * 1000:.0f} mm)" for i, e in zip(waypoints, errors, strict=True)
        )
        super().__init__(f"waypoints out of reach (index, miss): {shown}")


@dataclass(frozen=True)
class Reach:
    """One inverse-kinematics answer."""

    angles: FloatArray  # (7,) in JOINT_NAMES order, inside the limits
    position_error_m: float
    axis_error_rad: float  # 0 when no axis was asked for


@dataclass(frozen=True)
class ArmPath:
    """Joint angles for each waypoint of a held-object path."""

    angles: FloatArray  # (T, 7)
    position_error_m: FloatArray  # (T,)
    axis_error_rad: FloatArray  # (T,)


def kind_words(kind: str) -> frozenset[str]:
    """The words of an object kind: ``glass_of_water`` is a glass, ``hot_mug`` a mug."""
    return frozenset(kind.lower().replace("-", "_").split("_"))


def grip_axis(held: HeldObject) -> int:
    """Which column of the gripper frame the held object's axis is: 2 (z) or 0 (x)."""
    return 2 if kind_words(held.kind) & UPRIGHT_KINDS else 0


def to_base(robot: RobotPose, points: FloatArray) -> FloatArray:
    """Room points (N, 3) in the robot's base frame."""
    c, s = math.cos(robot.theta), math.sin(robot.theta)
    p = np.atleast_2d(np.asarray(points, dtype=float)) - np.array([robot.x, robot.y, 0.0])
    return np.column_stack([c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1], p[:, 2]])


def _rotate_to_base(robot: RobotPose, vectors: FloatArray) -> FloatArray:
    c, s = math.cos(robot.theta), math.sin(robot.theta)
    v = np.atleast_2d(np.asarray(vectors, dtype=float))
    return np.column_stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]])


def gripper_frames(point: FloatArray, axis: FloatArray, column: int) -> list[FloatArray]:
    """Gripper frames (3, 3) that put ``axis`` (3,) in ``column``, one per turn of :data:`ROLLS`.

    The first has the gripper as level as the axis allows: a blade's flat side up, a
    glass grasped from the shoulder's side. All in the base frame.
    """
    a = axis / np.linalg.norm(axis)
    if column == 0:
        hint = np.array([0.0, 0.0, 1.0])
    else:
        hint = point - np.asarray(SHOULDER_M)
        hint[2] = 0.0
    hint = hint - a * float(hint @ a)
    if np.linalg.norm(hint) < 1e-3:  # axis along the hint: any perpendicular will do
        hint = np.cross(a, [0.0, 1.0, 0.0])
        if np.linalg.norm(hint) < 1e-3:
            hint = np.cross(a, [1.0, 0.0, 0.0])
    hint /= np.linalg.norm(hint)
    other = np.cross(a, hint)
    frames = []
    for roll in ROLLS:
        b = math.cos(roll) * hint + math.sin(roll) * other
        if column == 0:  # x = axis, z = b, y = z x x
            frame = np.column_stack([a, np.cross(b, a), b])
        else:  # z = axis, x = b, y = z x x
            frame = np.column_stack([b, np.cross(a, b), a])
        frames.append(frame)
    return frames


def _rank(reach: Reach) -> tuple[bool, float, float]:
    """Order of preference: the point reached first, then the axis, then the point."""
    return (reach.position_error_m > POSITION_TOL_M, reach.axis_error_rad, reach.position_error_m)


class ArmSolver:
    """The arm model in its own pybullet DIRECT client, base at the origin."""

    def __init__(self) -> None:
        self.client = pybullet.connect(pybullet.DIRECT)
        self.robot = pybullet.loadURDF(
            str(pr2_arm_urdf_path()), useFixedBase=True, physicsClientId=self.client
        )
        by_name: dict[str, int] = {}
        tool = -1
        for i in range(pybullet.getNumJoints(self.robot, physicsClientId=self.client)):
            info = pybullet.getJointInfo(self.robot, i, physicsClientId=self.client)
            by_name[info[1].decode()] = i
            if info[12].decode() == TOOL_LINK:
                tool = i
        self.joints = [by_name[name] for name in JOINT_NAMES]
        self.tool = tool
        self.lock = threading.RLock()

    def _set(self, angles: FloatArray) -> None:
        for joint, angle in zip(self.joints, angles, strict=True):
            pybullet.resetJointState(self.robot, joint, float(angle), physicsClientId=self.client)

    def tool_pose(self, angles: FloatArray) -> tuple[FloatArray, FloatArray]:
        """pybullet's forward kinematics: tool point (3,) and frame (3, 3), base frame."""
        self._set(angles)
        state = pybullet.getLinkState(
            self.robot, self.tool, computeForwardKinematics=True, physicsClientId=self.client
        )
        frame = np.array(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return np.array(state[4]), frame

    def _attempt(
        self, target: FloatArray, frame: FloatArray | None, seed: FloatArray
    ) -> tuple[FloatArray, float, FloatArray]:
        angles = np.clip(seed, LOWER, UPPER)
        self._set(angles)
        orientation = None if frame is None else list(quaternion_from_matrix(frame))
        error = math.inf
        rotation = np.eye(3)
        for _ in range(ROUNDS):
            kwargs = {} if orientation is None else {"targetOrientation": orientation}
            solved = pybullet.calculateInverseKinematics(
                self.robot,
                self.tool,
                target.tolist(),
                lowerLimits=LOWER.tolist(),
                upperLimits=UPPER.tolist(),
                jointRanges=(UPPER - LOWER).tolist(),
                restPoses=angles.tolist(),
                maxNumIterations=ITERATIONS,
                residualThreshold=1e-5,
                physicsClientId=self.client,
                **kwargs,
            )
            angles = np.clip(np.asarray(solved[: len(self.joints)]), LOWER, UPPER)
            position, rotation = self.tool_pose(angles)
            error = float(np.linalg.norm(position - target))
            if error < POSITION_TOL_M / 5 and (
                frame is None or float(np.abs(rotation - frame).max()) < AXIS_TOL_RAD / 5
            ):
                break
        return angles, error, rotation

    def solve(
        self,
        target: FloatArray,
        *,
        axis: FloatArray | None = None,
        column: int = 0,
        seeds: tuple[FloatArray, ...] = SEEDS,
        near: FloatArray | None = None,
    ) -> Reach:
        """Angles that bring the tool point to ``target`` (3,), base frame; with ``axis``
        (3,), the gripper's ``column`` along it where some orientation allows, the
        orientations nearest the gripper frame ``near`` (3, 3) tried first."""
        target = np.asarray(target, dtype=float)
        best: Reach | None = None
        with self.lock:
            frames: list[FloatArray | None] = (
                [None] if axis is None else list(gripper_frames(target, axis, column))
            )
            if near is not None:  # largest trace of near^T frame: the smallest turn
                frames.sort(key=lambda f: -float(np.trace(near.T @ f)) if f is not None else 0.0)
            for seed in (*seeds, *RANDOM_SEEDS):
                for frame in frames:
                    angles, error, rotation = self._attempt(target, frame, seed)
                    axis_error = 0.0
                    if axis is not None:
                        cosine = float(rotation[:, column] @ axis) / float(np.linalg.norm(axis))
                        axis_error = math.acos(max(-1.0, min(1.0, cosine)))
                    reach = Reach(angles, error, axis_error)
                    if error <= POSITION_TOL_M and axis_error <= AXIS_TOL_RAD:
                        return reach
                    if best is None or _rank(reach) < _rank(best):
                        best = reach
            if axis is not None and best is not None and best.position_error_m > POSITION_TOL_M:
                # No orientation reached the point: the point alone, then the axis is reported.
                position_only = self.solve(target, seeds=seeds)
                if position_only.position_error_m < best.position_error_m:
                    _, rotation = self.tool_pose(position_only.angles)
                    cosine = float(rotation[:, column] @ axis) / float(np.linalg.norm(axis))
                    best = Reach(
                        position_only.angles,
                        position_only.position_error_m,
                        math.acos(max(-1.0, min(1.0, cosine))),
                    )
        assert best is not None
        return best

    def close(self) -> None:
        if pybullet.isConnected(self.client):
            pybullet.disconnect(self.client)


_SOLVER: ArmSolver | None = None
_SOLVER_LOCK = threading.Lock()


def solver() -> ArmSolver:
    """This process's solver (made on first use)."""
    global _SOLVER
    with _SOLVER_LOCK:
        if _SOLVER is None:
            _SOLVER = ArmSolver()
        return _SOLVER


def reachable(robot: RobotPose, point: FloatArray) -> bool:
    """Whether the tool point can be at room ``point`` (3,) with the robot at ``robot``."""
    target = to_base(robot, point)[0]
    # Beyond the arm's full length from the shoulder: no need to ask the solver.
    if np.linalg.norm(target - np.asarray(SHOULDER_M)) > ARM_SPAN_M:
        return False
    return solver().solve(target).position_error_m <= POSITION_TOL_M


class ReachabilityGrid:
    """:func:`reachable` answered from a grid precomputed over a box of the room.

    Grid points every ``step_m`` over the box (both ends included) are checked
    once; a point inside the box counts as reachable when all eight corners of
    its cell are (so the grid errs on the side of "out of reach" at the edge of
    the arm's reach). Points outside the box are checked exactly.
    """

    def __init__(
        self,
        robot: RobotPose,
        lower: tuple[float, float, float],
        upper: tuple[float, float, float],
        step_m: float,
    ) -> None:
        self.robot = robot
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.step = step_m
        counts = np.maximum(np.ceil((self.upper - self.lower) / step_m).astype(int) + 1, 2)
        axes = [self.lower[k] + step_m * np.arange(counts[k]) for k in range(3)]
        mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        self.ok = np.array([reachable(robot, p) for p in mesh]).reshape(tuple(counts))

    def __call__(self, point: FloatArray) -> bool:
        p = np.asarray(point, dtype=float)
        if np.any(p < self.lower) or np.any(p > self.upper):
            return reachable(self.robot, p)
        cell = np.minimum(((p - self.lower) // self.step).astype(int), np.array(self.ok.shape) - 2)
        i, j, k = cell
        return bool(self.ok[i : i + 2, j : j + 2, k : k + 2].all())


class BaseLattice:
    """:func:`reachable` answered from a lattice in the robot's base frame, filled lazily.

    The arm's reach does not depend on where the robot stands, so one lattice of
    points every ``step_m`` in the base frame serves every scene and every robot
    pose: a lattice point is checked by inverse kinematics the first time a
    query needs it, then remembered. A point counts as reachable when all eight
    corners of its lattice cell are (as :class:`ReachabilityGrid`: it errs on the
    side of "out of reach" at the edge of the arm's reach).
    """

    def __init__(self, step_m: float) -> None:
        self.step = step_m
        self.known: dict[tuple[int, int, int], bool] = {}
        self.solved = 0  # inverse kinematics run so far, one per new lattice point
        self.lock = threading.Lock()

    def _corner(self, index: tuple[int, int, int]) -> bool:
        with self.lock:
            ok = self.known.get(index)
            if ok is None:
                point = np.asarray(index, dtype=float) * self.step
                ok = bool(
                    np.linalg.norm(point - np.asarray(SHOULDER_M)) <= ARM_SPAN_M
                    and solver().solve(point).position_error_m <= POSITION_TOL_M
                )
                self.solved += 1
                self.known[index] = ok
            return ok

    def base_point(self, target: FloatArray) -> bool:
        """Whether base-frame ``target`` (3,) is reachable by the lattice's rule."""
        lo = np.floor(np.asarray(target, dtype=float) / self.step).astype(int)
        if np.linalg.norm(np.asarray(target) - np.asarray(SHOULDER_M)) > ARM_SPAN_M:
            return False
        return all(
            self._corner((int(lo[0] + i), int(lo[1] + j), int(lo[2] + k)))
            for i in (0, 1)
            for j in (0, 1)
            for k in (0, 1)
        )


_LATTICES: dict[float, BaseLattice] = {}


def base_lattice(step_m: float) -> BaseLattice:
    """This process's lattice of spacing ``step_m`` (made on first use, shared by all scenes)."""
    with _SOLVER_LOCK:
        return _LATTICES.setdefault(step_m, BaseLattice(step_m))


def reachability_for(
    scene: ManipulationScene, *, grid_step_m: float | None = None
) -> Callable[[FloatArray], bool]:
    """``point (3,) -> bool`` for ``scene``'s robot pose: the trajectory sampler's hook.

    Exact (one inverse kinematics per call, 1 ms reachable to 10 ms not) by default;
    with ``grid_step_m``, the process's :class:`BaseLattice` of that spacing, cached
    across scenes (a few microseconds a call once its corners are known).
    """
    robot = scene.robot
    if grid_step_m is not None:
        lattice = base_lattice(grid_step_m)

        def on_lattice(point: FloatArray) -> bool:
            return lattice.base_point(to_base(robot, point)[0])

        return on_lattice

    def check(point: FloatArray) -> bool:
        return reachable(robot, point)

    return check


def solve_path(
    scene: ManipulationScene, path: HeldPath, *, max_axis_error_rad: float | None = None
) -> ArmPath:
    """Joint angles (T, 7) that carry the held object along ``path``.

    Raises :class:`UnreachableError` listing every waypoint whose position is
    missed by more than :data:`POSITION_TOL_M` (or whose axis is off by more than
    ``max_axis_error_rad``, when given).
    """
    positions, axes, _ = path.arrays()
    return solve_poses(
        scene.robot, scene.held, positions, axes, max_axis_error_rad=max_axis_error_rad
    )


def solve_poses(
    robot: RobotPose,
    held: HeldObject,
    positions: FloatArray,
    axes: FloatArray,
    *,
    max_axis_error_rad: float | None = None,
) -> ArmPath:
    """:func:`solve_path` for room positions (T, 3) and unit axes (T, 3).

    Each waypoint is seeded with the previous answer first, so the arm moves
    smoothly from one to the next.
    """
    targets = to_base(robot, positions)
    base_axes = _rotate_to_base(robot, axes)
    column = grip_axis(held)
    arm = solver()
    angles = np.zeros((len(targets), len(JOINT_NAMES)))
    position_error = np.zeros(len(targets))
    axis_error = np.zeros(len(targets))
    previous: FloatArray | None = None
    for i, (target, axis) in enumerate(zip(targets, base_axes, strict=True)):
        seeds = SEEDS if previous is None else (previous, *SEEDS)
        near = None if previous is None else tool_pose(previous)[1]
        reach = arm.solve(target, axis=axis, column=column, seeds=seeds, near=near)
        angles[i] = reach.angles
        position_error[i] = reach.position_error_m
        axis_error[i] = reach.axis_error_rad
        if reach.position_error_m <= POSITION_TOL_M:
            previous = reach.angles
    bad = position_error > POSITION_TOL_M
    if max_axis_error_rad is not None:
        bad |= axis_error > max_axis_error_rad
    if bad.any():
        index = np.flatnonzero(bad)
        raise UnreachableError(index.tolist(), position_error[index].tolist())
    return ArmPath(angles, position_error, axis_error)
