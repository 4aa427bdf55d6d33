"""Held-object paths sampled in a scene's workspace: smooth, reachable, diverse.

A path (:class:`~planit.manipulation.spec.HeldPath`) is drawn as

1. control points: a start and a goal over the surface and 1-3 via points,
   each uniform in the workspace or, with probability :data:`NEAR_TARGET_SHARE`,
   within :data:`NEAR_TARGET_M` of a random target (people and objects are
   what the crowd judges the path by);
2. an axis per control point: at a random person's head (with noise), away
   from the nearest person, or uniform on the sphere;
3. a clamped cubic spline through the control points (zero velocity at both
   ends) and through the axes (renormalised), sampled at :data:`RATE_HZ` over
   a duration uniform in :data:`DURATION_S`.

A path is kept only if every sample lies in the workspace and is
``reachable``. :func:`sample_paths` draws :data:`CANDIDATES_PER_PATH` times
as many candidates as asked for and keeps a diverse subset by greedy
farthest-point selection under :func:`path_distance`.

Reachability is a hook, ``Callable[[FloatArray (3,)], bool]``: pybullet's
inverse kinematics of the PR2 arm plugs in there. Without one,
:func:`shoulder_reach` (decision, also in docs/manipulation.md): the point is
between :data:`REACH_MIN_M` and :data:`REACH_MAX_M` from the right shoulder
(:data:`SHOULDER_RIGHT_M` to the robot's right of its centre, at
:data:`SHOULDER_HEIGHT_M`, a PR2 with its torso half raised) and at least
:data:`REACH_FORWARD_M` in front of it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.interpolate import CubicSpline

from planit.affordance.densities import FloatArray
from planit.manipulation.spec import HeldPath, ManipulationScene, RobotPose, targets

Reachable = Callable[[FloatArray], bool]

RATE_HZ = 10.0
DURATION_S = (3.0, 6.0)
SHOULDER_RIGHT_M = 0.19
SHOULDER_HEIGHT_M = 1.05
REACH_MIN_M = 0.30
REACH_MAX_M = 0.95
REACH_FORWARD_M = 0.10
NEAR_TARGET_SHARE = 0.5
NEAR_TARGET_M = (0.08, 0.35)
#: Shares of control-point axes at a head and away from the nearest person (the rest uniform).
AT_HEAD_SHARE = 0.35
AWAY_SHARE = 0.25
#: SD (radians, per component of a unit vector) of the noise on an aimed axis.
AXIS_NOISE = 0.25
#: A spline of axes this short somewhere passes near the sphere's centre: the path is redrawn.
MIN_AXIS_NORM = 0.2
CANDIDATES_PER_PATH = 4
TRIES_PER_PATH = 200
#: Weight (m per unit of 1 - cos) of axis differences in :func:`path_distance`.
AXIS_WEIGHT_M = 0.2
#: Samples along each path when two paths are compared.
COMPARE_SAMPLES = 20


def shoulder(robot: RobotPose) -> FloatArray:
    """The robot's right shoulder, (3,)."""
    c, s = math.cos(robot.theta), math.sin(robot.theta)
    return np.array(
        [robot.x + SHOULDER_RIGHT_M * s, robot.y - SHOULDER_RIGHT_M * c, SHOULDER_HEIGHT_M]
    )


def shoulder_reach(robot: RobotPose) -> Reachable:
    """The default reachability of ``robot``: an annulus around its right shoulder, in front."""
    centre = shoulder(robot)
    heading = np.array([math.cos(robot.theta), math.sin(robot.theta), 0.0])

    def reachable(point: FloatArray) -> bool:
        d = np.asarray(point, dtype=float) - centre
        return bool(
            REACH_MIN_M <= np.linalg.norm(d) <= REACH_MAX_M and d @ heading >= REACH_FORWARD_M
        )

    return reachable


def reachable_mask(points: FloatArray, reachable: Reachable) -> np.ndarray:
    """``reachable`` of every point (N, 3), as a boolean array (N,)."""
    return np.fromiter((reachable(p) for p in np.asarray(points, dtype=float)), bool, len(points))


def in_workspace(scene: ManipulationScene, points: FloatArray) -> np.ndarray:
    """Whether each point (N, 3) is inside the scene's workspace box, (N,)."""
    lo, hi = (np.asarray(c, dtype=float) for c in scene.workspace)
    p = np.asarray(points, dtype=float)
    return np.asarray(((p >= lo) & (p <= hi)).all(axis=1))


def _unit(v: FloatArray) -> FloatArray:
    return np.asarray(v / np.linalg.norm(v, axis=-1, keepdims=True), dtype=float)


def _control_point(
    rng: np.random.Generator, scene: ManipulationScene, reachable: Reachable, near: FloatArray
) -> FloatArray | None:
    lo, hi = (np.asarray(c, dtype=float) for c in scene.workspace)
    for _ in range(40):
        if len(near) and rng.uniform() < NEAR_TARGET_SHARE:
            centre = near[rng.integers(len(near))]
            p = centre + _unit(rng.normal(size=3)) * rng.uniform(*NEAR_TARGET_M)
        else:
            p = rng.uniform(lo, hi)
        if in_workspace(scene, p[None])[0] and reachable(p):
            return np.asarray(p, dtype=float)
    return None


def _control_axis(rng: np.random.Generator, point: FloatArray, heads: FloatArray) -> FloatArray:
    u = rng.uniform()
    if u < AT_HEAD_SHARE + AWAY_SHARE:
        head = (
            heads[rng.integers(len(heads))]
            if u < AT_HEAD_SHARE
            else heads[np.argmin(np.linalg.norm(heads - point, axis=1))]
        )
        aim = _unit(head - point) * (1.0 if u < AT_HEAD_SHARE else -1.0)
        return _unit(aim + rng.normal(0.0, AXIS_NOISE, 3))
    return _unit(rng.normal(size=3))


def sample_path(
    rng: np.random.Generator, scene: ManipulationScene, reachable: Reachable | None = None
) -> HeldPath:
    """One reachable, smooth held-object path in ``scene`` (the module docstring)."""
    reachable = reachable or shoulder_reach(scene.robot)
    near = np.array([t.position for t in targets(scene)], dtype=float).reshape(-1, 3)
    heads = np.array([p.head for p in scene.people])
    for _ in range(TRIES_PER_PATH):
        n_control = 2 + int(rng.integers(1, 4))
        points = [_control_point(rng, scene, reachable, near) for _ in range(n_control)]
        if any(p is None for p in points):
            continue
        control = np.array(points)
        axes = np.array([_control_axis(rng, p, heads) for p in control])
        duration = float(rng.uniform(*DURATION_S))
        n = round(duration * RATE_HZ) + 1
        times = np.arange(n) / RATE_HZ
        knots = np.linspace(0.0, times[-1], n_control)
        positions = CubicSpline(knots, control, bc_type="clamped")(times)
        raw = CubicSpline(knots, axes, bc_type="clamped")(times)
        norms = np.linalg.norm(raw, axis=1)
        if norms.min() < MIN_AXIS_NORM:
            continue
        if (
            not in_workspace(scene, positions).all()
            or not reachable_mask(positions, reachable).all()
        ):
            continue
        return HeldPath(
            positions=[tuple(map(float, p)) for p in positions],
            axes=[tuple(map(float, a)) for a in raw / norms[:, None]],
            times=[float(t) for t in times],
        )
    raise RuntimeError(f"{scene.id}: no reachable path in {TRIES_PER_PATH} tries")


def _resampled(path: HeldPath) -> tuple[FloatArray, FloatArray]:
    positions, axes, times = path.arrays()
    s = np.linspace(0.0, times[-1], COMPARE_SAMPLES)
    p = np.stack([np.interp(s, times, positions[:, k]) for k in range(3)], axis=1)
    a = np.stack([np.interp(s, times, axes[:, k]) for k in range(3)], axis=1)
    return p, _unit(a)


def path_distance(a: HeldPath, b: HeldPath) -> float:
    """Mean distance (m) between two paths at equal fractions of their durations, plus
    :data:`AXIS_WEIGHT_M` times the mean 1 - cos of their axes' angle."""
    pa, xa = _resampled(a)
    pb, xb = _resampled(b)
    return float(
        np.linalg.norm(pa - pb, axis=1).mean()
        + AXIS_WEIGHT_M * (1.0 - (xa * xb).sum(axis=1)).mean()
    )


def sample_paths(
    rng: np.random.Generator,
    scene: ManipulationScene,
    n: int,
    reachable: Reachable | None = None,
) -> list[HeldPath]:
    """``n`` diverse paths: farthest-point selection from ``CANDIDATES_PER_PATH * n`` candidates."""
    pool = [sample_path(rng, scene, reachable) for _ in range(CANDIDATES_PER_PATH * n)]
    chosen = [0]
    nearest = np.array([path_distance(pool[0], p) for p in pool])
    while len(chosen) < min(n, len(pool)):
        nxt = int(np.argmax(nearest))
        chosen.append(nxt)
        nearest = np.minimum(nearest, [path_distance(pool[nxt], p) for p in pool])
    return [pool[i] for i in chosen]
