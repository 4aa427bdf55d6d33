"""Turning a planner's polyline into a timed trajectory, and comparing trajectories.

A trajectory is a ``(T, 4)`` array of waypoints ``x, y, theta, t`` (metres,
radians, seconds), spaced a fixed arc length apart and timed at a constant
walking speed, so waypoint ``i`` is reached at ``t = i * spacing / speed``.
"""

from __future__ import annotations

import math

import numpy as np

from planit.planning.collision import CollisionWorld
from planit.world import geometry
from planit.world.geometry import FloatArray
from planit.world.spec import EnvironmentSpec

#: Headings tried, in this order, when the footprint at the path's tangent collides:
#: the PR2 base is holonomic and may turn its body away from its direction of travel.
#: A square repeats every 90°, so ±45° covers every orientation.
HEADING_OFFSETS_RAD = tuple(math.radians(d) * s for d in range(5, 50, 5) for s in (1, -1))
#: Distance within which the robot is in a person's personal space (Hall's 1.2 m social
#: zone less the robot's half-width): used to call a path one that cuts through an activity.
PERSONAL_SPACE_M = 0.8


def shortcut(
    path: FloatArray,
    world: CollisionWorld,
    radius: float,
    rng: np.random.Generator,
    *,
    tries: int = 60,
) -> FloatArray:
    """Random shortcutting: replace stretches by straight segments that stay free.

    path : (K, 2) -> (K', 2), K' <= K. Deterministic for a given ``rng`` state.
    """
    pts = [np.asarray(p, dtype=float) for p in path]
    for _ in range(tries):
        if len(pts) < 3:
            break
        i, j = sorted(rng.choice(len(pts), size=2, replace=False).tolist())
        if j - i < 2:
            continue
        if world.segment_free(pts[i], pts[j], radius):
            pts = pts[: i + 1] + pts[j:]
    # A final greedy pass removes the vertices that are still unnecessary.
    out = [pts[0]]
    k = 0
    while k < len(pts) - 1:
        far = len(pts) - 1
        while far > k + 1 and not world.segment_free(pts[k], pts[far], radius):
            far -= 1
        out.append(pts[far])
        k = far
    return np.array(out)


def smooth_corners(
    path: FloatArray, world: CollisionWorld, radius: float, *, passes: int = 3
) -> FloatArray:
    """Chaikin corner cutting, keeping the ends; a pass that would collide is not applied.

    path : (K, 2) -> (K'', 2)
    """
    current = np.asarray(path, dtype=float)
    for _ in range(passes):
        if len(current) < 3:
            return current
        a, b = current[:-1], current[1:]
        q = 0.75 * a + 0.25 * b
        r = 0.25 * a + 0.75 * b
        inner = np.stack([q, r], axis=1).reshape(-1, 2)[1:-1]
        candidate = np.vstack([current[:1], inner, current[-1:]])
        if all(
            world.segment_free(candidate[k], candidate[k + 1], radius)
            for k in range(len(candidate) - 1)
        ):
            current = candidate
        else:
            return current
    return current


def path_length(path: FloatArray) -> float:
    """Sum of segment lengths of (K, >=2) points."""
    return float(np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1).sum())


def resample(path: FloatArray, spacing: float) -> FloatArray:
    """Points every ``spacing`` metres of arc length along a (K, 2) polyline -> (T, 2).

    Both ends are kept: the last step is between 0.5 and 1.5 ``spacing`` long,
    so that it ends on the goal. See :func:`arc_stations` for their arc lengths.
    """
    stations = arc_stations(path, spacing)
    s = _cumulative_length(path)
    return np.stack(
        [np.interp(stations, s, path[:, 0]), np.interp(stations, s, path[:, 1])], axis=1
    )


def _cumulative_length(path: FloatArray) -> FloatArray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1))])


def arc_stations(path: FloatArray, spacing: float) -> FloatArray:
    """Arc lengths (T,) at which :func:`resample` puts its points."""
    total = float(_cumulative_length(path)[-1])
    n = max(2, math.floor(total / spacing + 1e-9) + 1)
    stations = np.arange(n) * spacing
    # End exactly at the goal: stretch the last step rather than add a sliver of one.
    if total - stations[-1] > spacing / 2:
        stations = np.append(stations, total)
    else:
        stations[-1] = total
    return np.asarray(stations, dtype=np.float64)


def tangent_headings(points: FloatArray) -> FloatArray:
    """Direction of travel at each of (T, 2) points, smoothed over neighbours -> (T,)."""
    forward = np.gradient(points, axis=0)
    kernel = np.array([1.0, 2.0, 3.0, 2.0, 1.0])
    padded = np.pad(forward, ((2, 2), (0, 0)), mode="edge")
    smoothed = np.stack(
        [np.convolve(padded[:, d], kernel / kernel.sum(), mode="valid") for d in range(2)], axis=1
    )
    headings: FloatArray = np.arctan2(smoothed[:, 1], smoothed[:, 0])
    return headings


def assign_headings(points: FloatArray, world: CollisionWorld) -> FloatArray | None:
    """Headings for (T, 2) points: the tangent where the footprint fits, else the nearest
    turned heading that fits; ``None`` if some waypoint fits at no heading -> (T,)."""
    headings = tangent_headings(points)
    poses = np.column_stack([points, headings])
    blocked = world.footprint_collisions(poses)
    for offset in HEADING_OFFSETS_RAD:
        if not blocked.any():
            break
        idx = np.flatnonzero(blocked)
        trial = np.column_stack([points[idx], headings[idx] + offset])
        fixed = ~world.footprint_collisions(trial)
        headings[idx[fixed]] = headings[idx[fixed]] + offset
        blocked[idx[fixed]] = False
    if blocked.any():
        return None
    return np.asarray(geometry.wrap_angle(headings))


def timed_waypoints(
    points: FloatArray, headings: FloatArray, stations: FloatArray, speed: float
) -> FloatArray:
    """(T, 2) points, (T,) headings and (T,) arc lengths -> (T, 4) ``x, y, theta, t``.

    Time runs with arc length at a constant ``speed``: between stations the robot
    follows the smoothed path, so a chord across a corner takes the arc's time.
    """
    return np.column_stack([points, headings, stations / speed])


def hausdorff(a: FloatArray, b: FloatArray) -> float:
    """Symmetric Hausdorff distance between two (T, >=2) waypoint sets, metres."""
    d = np.linalg.norm(a[:, None, :2] - b[None, :, :2], axis=-1)
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def cuts_through_activity(waypoints: FloatArray, spec: EnvironmentSpec) -> bool:
    """Whether a path crosses an at-a-distance activity's human-target line or enters a
    person's personal space (``PERSONAL_SPACE_M``)."""
    pts = waypoints[:, :2]
    for human in spec.humans:
        if np.linalg.norm(pts - human.pose.xy, axis=1).min() < PERSONAL_SPACE_M:
            return True
    a, b = pts[:-1], pts[1:]
    for activity in spec.activities:
        if not activity.type.at_a_distance:
            continue
        h = spec.humans_by_id[activity.human].pose.xy[None]
        o = spec.target_position(activity)[None]
        if geometry.segments_cross(a, b, h, o).any():
            return True
    return False
