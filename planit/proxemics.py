"""A hand-written proxemic preference: where a robot annoys people, outside the PlanIt family.

The PlanIt cost is a prior-weighted mixture over activity instances of smooth
products von Mises x Beta x Gaussian, all measured in the frame of the
human-target axis. The rules below are what a human-robot-interaction engineer
would write by hand instead; they break that family on purpose:

- they belong to *every* person (an idle one too), oriented by where the person
  faces, not by the axis to a target;
- they have sharp edges: constant-width strips, a half-plane behind a worker, a
  near-step at the intimate distance, where the mixture only has smooth bumps
  and wedges (its angular factors widen with distance, a strip does not);
- they add up: a second person does not dilute the first one's cost, as the
  normalised mixture priors do.

Distances to a person are *gaps* between bodies: centre distance minus the
person's radius (0.25 m standing, 0.35 m seated, :mod:`planit.world.vocabulary`)
minus the robot's radius (:data:`ROBOT_RADIUS_M`, the PR2 footprint's inscribed
disk), so every cost is that of the robot's centre standing there. Costs are
in "annoyance" units and rules add: interfering with an activity costs up to 3,
the personal-space egg up to 2, brushing past (the intimate step) 2 more. The
rules, with their numbers and why:

1. **Personal space** (every person). An egg in the person's facing frame:
   the cost falls linearly from ``PERSONAL_COST`` = 2 at touching to 0 at a
   gap of ``PERSONAL_FRONT_M`` = 1.2 m in front (the outer edge of Hall's
   personal distance), ``PERSONAL_SIDE_M`` = 0.6 m to the sides and
   ``PERSONAL_BACK_M`` = 0.4 m behind, with elliptic interpolation in between:
   people guard the space they look into (as in Kirby's asymmetric Gaussian).
   On top, a near-hard *intimate zone*: ``INTIMATE_COST`` = 2 inside a gap of
   ``INTIMATE_GAP_M`` = 0.25 m, in every direction, a linear ramp 4 cm wide.
   Hall's intimate distance between people is 0.45 m; the planner already
   keeps 5 cm off anyone, and with 0.45 m 31 % of the waypoints of 120
   sampled trajectories (12 generated rooms) were "intimate", which left the
   other rules no say in what is bad.
2. **Sight lines** (watching, interacting). A strip of constant half-width
   ``SIGHT_HALF_WIDTH_M`` (the robot's radius + 10 cm: the robot's body meets
   the line) from the person's eyes to the TV, or between two talkers. Crossing
   a watcher's strip costs ``SIGHT_FAR_COST`` = 1.5 at the TV, rising linearly
   to ``SIGHT_NEAR_COST`` = 3 at the watcher: near the eyes the robot hides
   more of the screen. Cutting through a conversation costs ``TALK_COST`` = 2.5
   along its whole length; a pair of talkers counts once however many of their
   activities name each other.
3. **Path ahead** (walking). A strip of half-width ``WALK_HALF_WIDTH_M`` (the
   walker's and the robot's radii + 10 cm: where they would bump) from the
   walker to their door, costing ``WALK_NEAR_COST`` = 3 at the walker, falling
   linearly to ``WALK_FAR_COST`` = 1 at the door: the sooner the walker
   reaches a spot, the worse it is to stand in it. Behind the walker: rule 1.
4. **Over the shoulder** (working). Behind the shoulder line of a person doing
   a *working* activity (the half-plane behind their facing), the cost falls
   linearly from ``SHOULDER_COST`` = 3 at touching to 0 at a gap of
   ``SHOULDER_REACH_M`` = 1.2 m: someone at a screen feels watched. Seated
   people who are not working only get rule 1.
5. **Arm reach** (reaching). The points within the robot's radius +
   ``ARM_CLEARANCE_M`` = 0.35 m (about half an arm's length) of the segment
   from the reaching person to the object (lamp, bookshelf), on the object's
   side of the person (round at the object, cut square at the person's centre),
   cost ``REACH_COST`` = 3 flat: an arm is out, and bumping into it is worse
   than brushing past someone.

Every rule is a function ``(points (N, 2), spec) -> (N,)`` in :data:`RULES`,
vectorised over points and people; :func:`proxemic_cost` is their sum at a
trajectory's waypoints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planit.affordance.densities import FloatArray
from planit.planning.robot import INSCRIBED_RADIUS_M
from planit.world.spec import Activity, EnvironmentSpec
from planit.world.vocabulary import ActivityType

#: The robot as a disk: the radius the planner keeps clear (PR2 base + safety margin).
ROBOT_RADIUS_M = INSCRIBED_RADIUS_M

PERSONAL_COST = 2.0
PERSONAL_FRONT_M = 1.2
PERSONAL_SIDE_M = 0.6
PERSONAL_BACK_M = 0.4
INTIMATE_COST = 2.0
INTIMATE_GAP_M = 0.25
#: Width of the linear ramp of the intimate step: "hard-ish", yet continuous.
INTIMATE_RAMP_M = 0.04

SIGHT_HALF_WIDTH_M = ROBOT_RADIUS_M + 0.1
SIGHT_NEAR_COST = 3.0
SIGHT_FAR_COST = 1.5
TALK_COST = 2.5

WALK_HALF_WIDTH_M = 0.25 + ROBOT_RADIUS_M + 0.1
WALK_NEAR_COST = 3.0
WALK_FAR_COST = 1.0

SHOULDER_COST = 3.0
SHOULDER_REACH_M = 1.2

REACH_COST = 3.0
ARM_CLEARANCE_M = 0.35

#: Below this a centre distance (metres) has no direction.
COINCIDENT_M = 1e-9

Rule = Callable[[FloatArray, EnvironmentSpec], FloatArray]


@dataclass(frozen=True)
class Strips:
    """K strips from ``start`` (K, 2) to ``end`` (K, 2): constant ``half_width`` (K,),
    cost ``near`` (K,) at the start falling linearly to ``far`` (K,) at the end."""

    start: FloatArray
    end: FloatArray
    half_width: FloatArray
    near: FloatArray
    far: FloatArray


def _along_across(
    points: FloatArray, start: FloatArray, end: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Metres along (N, K) from ``start`` towards ``end``, unsigned metres across (N, K),
    and the lengths (K,), for points (N, 2) and segments (K, 2) -> (K, 2)."""
    axis = end - start
    length = np.hypot(axis[:, 0], axis[:, 1])
    unit = axis / np.maximum(length, COINCIDENT_M)[:, None]
    offset = points[:, None, :] - start[None, :, :]
    along = (offset * unit[None]).sum(-1)
    across = np.abs(offset[..., 0] * unit[None, :, 1] - offset[..., 1] * unit[None, :, 0])
    return along, across, length


def strip_cost(points: FloatArray, strips: Strips) -> FloatArray:
    """Sum over the strips containing each point (N, 2) of the strip's cost there; (N,)."""
    if len(strips.start) == 0:
        return np.zeros(len(points))
    along, across, length = _along_across(points, strips.start, strips.end)
    inside = (across <= strips.half_width) & (along >= 0.0) & (along <= length)
    fraction = along / np.maximum(length, COINCIDENT_M)
    cost = strips.near + (strips.far - strips.near) * fraction
    return np.asarray(np.where(inside, cost, 0.0).sum(axis=1), dtype=float)


def _body_frame(
    points: FloatArray, spec: EnvironmentSpec, ids: list[str]
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """For points (N, 2) and the people ``ids`` (H): metres ahead of each person (N, H),
    metres to their left (N, H), and the body gap to the robot (N, H), floored at 0."""
    people = [spec.humans_by_id[i] for i in ids]
    centre = np.array([h.pose.xy for h in people]).reshape(-1, 2)
    theta = np.array([h.pose.theta for h in people])
    radius = np.array([h.radius for h in people])
    offset = points[:, None, :] - centre[None]
    cos, sin = np.cos(theta), np.sin(theta)
    ahead = offset[..., 0] * cos + offset[..., 1] * sin
    left = -offset[..., 0] * sin + offset[..., 1] * cos
    gap = np.maximum(np.hypot(ahead, left) - radius - ROBOT_RADIUS_M, 0.0)
    return ahead, left, gap


def personal_space(points: FloatArray, spec: EnvironmentSpec) -> FloatArray:
    """Rule 1: the egg of personal space and the intimate step, summed over people; (N,)."""
    if not spec.humans:
        return np.zeros(len(points))
    ahead, left, gap = _body_frame(points, spec, [h.id for h in spec.humans])
    centre = np.maximum(np.hypot(ahead, left), COINCIDENT_M)
    # The gap laid out along the direction to the point, measured against the egg.
    reach_ahead = np.where(ahead >= 0.0, PERSONAL_FRONT_M, PERSONAL_BACK_M)
    rho = np.hypot(gap * ahead / centre / reach_ahead, gap * left / centre / PERSONAL_SIDE_M)
    egg = PERSONAL_COST * np.clip(1.0 - rho, 0.0, 1.0)
    step = (INTIMATE_GAP_M + INTIMATE_RAMP_M / 2 - gap) / INTIMATE_RAMP_M
    intimate = INTIMATE_COST * np.clip(step, 0.0, 1.0)
    return np.asarray((egg + intimate).sum(axis=1), dtype=float)


def _activities(spec: EnvironmentSpec, kind: ActivityType) -> list[Activity]:
    return [a for a in spec.activities if a.type is kind]


def _segments(spec: EnvironmentSpec, activities: list[Activity]) -> tuple[FloatArray, FloatArray]:
    """Each activity's human (K, 2) and target (K, 2) positions."""
    k = len(activities)
    start = np.array([spec.humans_by_id[a.human].pose.xy for a in activities]).reshape(k, 2)
    end = np.array([spec.target_position(a) for a in activities]).reshape(k, 2)
    return start, end


def _strips(
    spec: EnvironmentSpec, activities: list[Activity], half_width: float, near: float, far: float
) -> Strips:
    """One strip per activity, from its human to its target, all of the same shape."""
    k = len(activities)
    start, end = _segments(spec, activities)
    return Strips(start, end, np.full(k, half_width), np.full(k, near), np.full(k, far))


def sight_lines(points: FloatArray, spec: EnvironmentSpec) -> FloatArray:
    """Rule 2: the watchers' and the talkers' strips; (N,)."""
    watching = _strips(
        spec,
        _activities(spec, ActivityType.watching),
        SIGHT_HALF_WIDTH_M,
        SIGHT_NEAR_COST,
        SIGHT_FAR_COST,
    )
    pairs: dict[frozenset[str], Activity] = {}
    for a in _activities(spec, ActivityType.interacting):
        pairs.setdefault(frozenset((a.human, a.target)), a)
    talking = _strips(spec, list(pairs.values()), SIGHT_HALF_WIDTH_M, TALK_COST, TALK_COST)
    return strip_cost(points, watching) + strip_cost(points, talking)


def path_ahead(points: FloatArray, spec: EnvironmentSpec) -> FloatArray:
    """Rule 3: the strip from each walker to their door; (N,)."""
    walking = _strips(
        spec,
        _activities(spec, ActivityType.walking),
        WALK_HALF_WIDTH_M,
        WALK_NEAR_COST,
        WALK_FAR_COST,
    )
    return strip_cost(points, walking)


def over_the_shoulder(points: FloatArray, spec: EnvironmentSpec) -> FloatArray:
    """Rule 4: the half-plane behind each working person, fading with the gap; (N,)."""
    workers = sorted({a.human for a in _activities(spec, ActivityType.working)})
    if not workers:
        return np.zeros(len(points))
    ahead, _left, gap = _body_frame(points, spec, workers)
    fade = np.clip(1.0 - gap / SHOULDER_REACH_M, 0.0, 1.0)
    return np.asarray(np.where(ahead < 0.0, SHOULDER_COST * fade, 0.0).sum(axis=1), dtype=float)


def arm_reach(points: FloatArray, spec: EnvironmentSpec) -> FloatArray:
    """Rule 5: the capsule from each reaching person to their object; (N,)."""
    reaching = _activities(spec, ActivityType.reaching)
    if not reaching:
        return np.zeros(len(points))
    along, across, length = _along_across(points, *_segments(spec, reaching))
    beyond = along - np.clip(along, 0.0, length)  # 0 beside the segment
    # Round at the object's end; cut square at the person, whose back has no arm.
    inside = (along >= 0.0) & (np.hypot(beyond, across) <= ROBOT_RADIUS_M + ARM_CLEARANCE_M)
    return np.asarray((inside * REACH_COST).sum(axis=1), dtype=float)


RULES: dict[str, Rule] = {
    "personal space": personal_space,
    "sight lines": sight_lines,
    "path ahead": path_ahead,
    "over the shoulder": over_the_shoulder,
    "arm reach": arm_reach,
}


def proxemic_cost(waypoints: FloatArray, spec: EnvironmentSpec) -> FloatArray:
    """The sum of :data:`RULES` at waypoints ``[x, y, …]`` (T, >=2) of ``spec``; (T,), >= 0."""
    points = np.asarray(waypoints, dtype=float)[:, :2]
    return np.asarray(sum((rule(points, spec) for rule in RULES.values()), np.zeros(len(points))))
