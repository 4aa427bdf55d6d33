"""Via points that make the sampler pass people closely and cross what they attend to.

Paths planned only between endpoints pass people only where the shortest way
between two endpoints happens to go: a seated person from whichever side faces
the open floor, some people not at all. Crowd labels then say little about the
sides of people the robot never passes, and EM cannot learn the direction of
their affordances. So the sampler also plans start -> via point -> goal through
two kinds of via point:

* **close passes**: for every person, in the four directions of their own frame
  (front = the way they face, left, behind, right), the spot nearest to them
  where the PR2 footprint fits, at most ``MAX_PASS_M`` from their position. A
  direction that is blocked is also tried turned by up to ``FAN_DEG`` either
  way, so a desk edge beside a worker does not rule out that whole side;
* **crossings**: for every at-a-distance activity (walker-door, watcher-TV,
  talker-talker), spots on its human-target segment at d̄ = 0.25, 0.5, 0.75,
  nudged along the segment (up to ``NUDGE`` of its length) to where the
  footprint fits.

The via point and both legs keep ``VIA_MARGIN_M`` more clearance than the
planner's test, so that the exact square still fits at some heading along them
(without it 44 of 152 tries in 10 rooms failed their heading check). Each via
point is reached from the endpoint pair whose straight line makes the
smallest detour through it; for a crossing, the two endpoints lie on opposite
sides of the activity's line, so the path crosses it rather than touching it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planit.planning.collision import CollisionWorld
from planit.planning.robot import INSCRIBED_RADIUS_M
from planit.world import geometry
from planit.world.geometry import BoolArray, FloatArray
from planit.world.spec import EnvironmentSpec

IntArray = NDArray[np.int64]

#: Farthest a close pass's via point may be from the person's position, metres.
MAX_PASS_M = 1.0
#: A trajectory "passes" a person when some waypoint is this close to their position.
CLOSE_PASS_M = 1.0
#: Extra clearance a close pass keeps over the planner's test (via point and legs), so
#: that the exact square still fits at some heading where the 2 cm grid rounds tightly.
VIA_MARGIN_M = 0.03
#: Radial search step for the nearest free spot, metres.
RADIAL_STEP_M = 0.02
#: Directions in the person's frame: angle from their facing, radians.
SIDES = {"front": 0.0, "left": math.pi / 2, "behind": math.pi, "right": -math.pi / 2}
#: A blocked direction is also tried turned by these angles (in this order of preference).
FAN_DEG = (0.0, 15.0, -15.0, 30.0, -30.0)
#: Where along an at-a-distance activity's human-target segment to cross it (d̄).
CROSSING_FRACTIONS = (0.25, 0.5, 0.75)
#: A blocked crossing spot is moved along the segment by these fractions of its length.
NUDGE = (0.0, 0.05, -0.05, 0.1, -0.1)
#: Headings at which the square footprint is tried at a via point (it repeats every 90°).
TRIAL_HEADINGS_RAD = tuple(np.radians([0.0, 15.0, 30.0, 45.0, 60.0, 75.0]).tolist())
#: Via points closer than this to an endpoint make a path that barely bends through them.
MIN_LEG_M = 0.5


@dataclass(frozen=True)
class ViaPoint:
    """A spot a close-pass trajectory is planned through."""

    xy: FloatArray  # (2,)
    #: What it passes, for the trajectory's record: "<human id> front", "<activity id> across 0.50".
    label: str
    #: Its order among the via points of the same person or activity (0 = the closest pass).
    rank: int
    #: For a crossing, the activity's human and target positions (2, 2); else ``None``.
    line: FloatArray | None = None


def via_points(spec: EnvironmentSpec, world: CollisionWorld) -> list[ViaPoint]:
    """Close passes of every person and crossings of every at-a-distance activity,
    ordered so that each person and activity gets one before any gets a second."""
    found = [*_close_pass_points(spec, world), *_crossing_points(spec, world)]
    ordered = sorted(found, key=lambda v: v.rank)  # stable: people first within a rank
    kept: list[ViaPoint] = []
    for via in ordered:
        # Two talkers' activities share one segment: one crossing spot is enough.
        if all(np.linalg.norm(via.xy - k.xy) >= 0.1 for k in kept):
            kept.append(via)
    return kept


def _close_pass_points(spec: EnvironmentSpec, world: CollisionWorld) -> list[ViaPoint]:
    """For each person, the nearest free spot in each of ``SIDES`` (where there is one)."""
    fan = np.radians(FAN_DEG)
    radii = np.arange(0.0, MAX_PASS_M + 1e-9, RADIAL_STEP_M)
    points: list[ViaPoint] = []
    for human in spec.humans:
        angles = human.pose.theta + np.array(list(SIDES.values()))[:, None] + fan[None, :]
        directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1)  # (4, F, 2)
        spots = human.pose.xy + directions[:, :, None, :] * radii[None, None, :, None]
        fits = _footprint_fits(world, spots.reshape(-1, 2)).reshape(spots.shape[:3])
        # The nearest fitting radius per ray, then the best ray per side (fan order breaks ties).
        first = np.where(fits.any(axis=2), np.argmax(fits, axis=2), len(radii))  # (4, F)
        best_ray = np.argmin(first, axis=1)
        sides = [
            (int(first[s, best_ray[s]]), name, spots[s, best_ray[s], first[s, best_ray[s]]])
            for s, name in enumerate(SIDES)
            if first[s, best_ray[s]] < len(radii)
        ]
        for rank, (_, name, xy) in enumerate(sorted(sides, key=lambda side: side[0])):
            points.append(ViaPoint(xy, f"{human.id} {name}", rank))
    return points


def _crossing_points(spec: EnvironmentSpec, world: CollisionWorld) -> list[ViaPoint]:
    """For each at-a-distance activity, free spots on its human-target segment."""
    shifts = np.array(CROSSING_FRACTIONS)[:, None] + np.array(NUDGE)[None, :]  # (C, N)
    points: list[ViaPoint] = []
    for activity in spec.activities:
        if not activity.type.at_a_distance:
            continue
        h = spec.humans_by_id[activity.human].pose.xy
        o = spec.target_position(activity)
        spots = h + shifts[..., None] * (o - h)  # (C, N, 2)
        fits = _footprint_fits(world, spots.reshape(-1, 2)).reshape(shifts.shape)
        # Middle of the segment first: it is the crossing most paths would make.
        order = np.argsort(np.abs(np.array(CROSSING_FRACTIONS) - 0.5), kind="stable")
        rank = 0
        for c in order:
            if fits[c].any():
                n = int(np.argmax(fits[c]))
                label = f"{activity.id} across {CROSSING_FRACTIONS[c]:.2f}"
                points.append(ViaPoint(spots[c, n], label, rank, np.stack([h, o])))
                rank += 1
    return points


def _footprint_fits(world: CollisionWorld, points: FloatArray) -> BoolArray:
    """Whether the footprint fits at each of (N, 2) points, with the via margin -> (N,)."""
    fits = world.clearance_at(points) >= INSCRIBED_RADIUS_M + VIA_MARGIN_M
    candidates = np.flatnonzero(fits)
    free_somehow = np.zeros(len(candidates), dtype=bool)
    for heading in TRIAL_HEADINGS_RAD:
        poses = np.column_stack([points[candidates], np.full(len(candidates), heading)])
        free_somehow |= ~world.footprint_collisions(poses)
    fits[candidates] = free_somehow
    result: BoolArray = fits
    return result


def endpoint_pairs_through(
    via: ViaPoint, ends: FloatArray, pairs: IntArray, max_length_m: float
) -> IntArray:
    """Endpoint pairs for a path through ``via``, smallest detour first.

    ends : (P, 2) endpoints; pairs : (Q, 2) indices of pairs that can be joined
    (already in the via point's free region) -> (Q', 2), only those whose two legs
    are each at least ``MIN_LEG_M`` and together at most ``max_length_m`` long, and,
    for a crossing, whose endpoints lie on opposite sides of the activity's line.
    """
    start, goal = ends[pairs[:, 0]], ends[pairs[:, 1]]
    leg_in = np.linalg.norm(via.xy - start, axis=1)
    leg_out = np.linalg.norm(goal - via.xy, axis=1)
    detour = leg_in + leg_out - np.linalg.norm(goal - start, axis=1)
    ok = (leg_in >= MIN_LEG_M) & (leg_out >= MIN_LEG_M) & (leg_in + leg_out <= max_length_m)
    if via.line is not None:
        h, o = via.line
        side = np.sign(_cross(o - h, start - h)) * np.sign(_cross(o - h, goal - h))
        ok &= side < 0
    order = np.argsort(np.where(ok, detour, np.inf), kind="stable")[: int(ok.sum())]
    result: IntArray = pairs[order]
    return result


def _cross(u: FloatArray, v: FloatArray) -> FloatArray:
    """z of the cross product of a (2,) vector with each of (N, 2) vectors -> (N,)."""
    result: FloatArray = u[0] * v[:, 1] - u[1] * v[:, 0]
    return result


def passed_by(waypoints: FloatArray, spec: EnvironmentSpec) -> frozenset[str]:
    """Ids of the people a trajectory passes within ``CLOSE_PASS_M`` and of the
    at-a-distance activities whose human-target segment it crosses.

    waypoints : (T, >=2)
    """
    pts = waypoints[:, :2]
    passed: set[str] = set()
    if spec.humans:
        people = np.array([h.pose.xy for h in spec.humans])  # (H, 2)
        nearest = np.linalg.norm(pts[:, None, :] - people[None], axis=-1).min(axis=0)
        passed |= {h.id for h, d in zip(spec.humans, nearest, strict=True) if d < CLOSE_PASS_M}
    lines = [a for a in spec.activities if a.type.at_a_distance]
    if lines:
        h = np.array([spec.humans_by_id[a.human].pose.xy for a in lines])
        o = np.array([spec.target_position(a) for a in lines])
        crossed = np.asarray(geometry.segments_cross(pts[:-1], pts[1:], h, o).any(axis=0))
        passed |= {a.id for a, c in zip(lines, crossed.tolist(), strict=True) if c}
    return frozenset(passed)


def sides_passed(waypoints: FloatArray, spec: EnvironmentSpec) -> frozenset[str]:
    """ "<human id> <side>" for each side of each person (a quadrant of their own frame,
    named as in ``SIDES``) where some waypoint comes within ``CLOSE_PASS_M``.

    waypoints : (T, >=2)
    """
    names = list(SIDES)
    passed: set[str] = set()
    for human in spec.humans:
        rel = waypoints[:, :2] - human.pose.xy
        near = rel[np.linalg.norm(rel, axis=1) < CLOSE_PASS_M]
        bearing = np.arctan2(near[:, 1], near[:, 0]) - human.pose.theta
        quadrants = np.unique(np.round(bearing / (np.pi / 2)).astype(int) % 4)
        passed |= {f"{human.id} {names[q]}" for q in quadrants.tolist()}
    return frozenset(passed)
