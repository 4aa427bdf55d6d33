"""Diverse PR2 trajectories through a room, as in the paper's dataset.

1. **Endpoints**: sensible places for a robot to start and stop — just inside a
   door, in the room's corners, in front of or beside furniture — wherever the
   footprint fits.
2. **Candidates**: for endpoint pairs at least ``min_separation_m`` apart, an
   RRT-Connect path (OMPL), shortcut and corner-smoothed, resampled every
   ``spacing_m`` and timed at ``speed_mps``. Each pair is also re-planned
   around obstacles dropped on the previous path's midpoint (the original
   system's diversification) and around the room's activities (so the set has
   paths that avoid people as well as paths that cut through what they do).
3. **Close passes** (``close_passes``, on by default): paths planned through a
   via point next to each person (front, sides, behind, as close as the
   footprint allows) or on an at-a-distance activity's human-target segment
   (:mod:`planit.planning.close_passes`). Each leg is shortcut and smoothed on
   its own, so the via point stays on the path. Without them a person is passed
   only where the shortest way between two endpoints happens to go: from one
   side, or not at all (measured in ``docs/environments.md``, "Close passes").
4. **Selection** (:mod:`planit.planning.selection`): greedy farthest-first by
   symmetric Hausdorff distance, every pair at least ``min_distance_m`` apart,
   mixing paths that cut through an activity with paths that avoid them, and
   keeping ``close_pass_share`` of the set (more while someone is not passed)
   for close passes.

Everything random comes from the ``numpy.random.Generator`` passed in; OMPL is
reseeded from it before every query, so a seed gives the same trajectories.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from planit.planning import close_passes, paths
from planit.planning.collision import GRID_RESOLUTION_M, CollisionWorld
from planit.planning.ompl_planner import plan_path
from planit.planning.robot import DEFAULT_SPEED_MPS, INSCRIBED_RADIUS_M
from planit.planning.selection import select_diverse
from planit.world.geometry import FloatArray
from planit.world.spec import EnvironmentSpec
from planit.world.vocabulary import ObjectType


@dataclass(frozen=True)
class SamplerConfig:
    """Knobs of :func:`sample_trajectories`, with the defaults the dataset uses."""

    n_trajectories: int = 20
    speed_mps: float = DEFAULT_SPEED_MPS
    #: Waypoint spacing along the path: 0.05 m at 0.5 m/s is a waypoint every 0.1 s.
    spacing_m: float = 0.05
    #: Longest video a trajectory may make, seconds (keeps crowd tasks short).
    max_duration_s: float = 14.5
    #: Endpoints closer than this make uninteresting paths; farther than the
    #: longest path would rarely make one short enough.
    min_separation_m: float = 1.8
    max_separation_m: float = 6.0
    #: Every two kept trajectories are at least this far apart (symmetric Hausdorff).
    min_distance_m: float = 0.35
    #: Obstacles dropped to diversify re-plans: radius, and how many re-plans per pair.
    drop_radius_m: float = 0.3
    replans_per_pair: int = 2
    #: Candidates gathered before selecting, as a multiple of ``n_trajectories``.
    candidate_factor: float = 3.0
    #: Also plan paths through via points next to each person and across each
    #: at-a-distance activity (off: the sampler as it was before close passes).
    close_passes: bool = True
    #: Share of the kept set reserved for close passes (when there are enough);
    #: more, up to half, while someone is passed by no kept trajectory.
    close_pass_share: float = 0.3


@dataclass(frozen=True)
class SampledTrajectory:
    waypoints: FloatArray  # (T, 4): x, y, theta, t
    cuts_activity: bool
    length_m: float
    #: The via point it was planned through ("<human id> left", "<activity id> across
    #: 0.50"), ``None`` for a path planned between endpoints only.
    close_pass: str | None = None
    #: People it passes within 1 m and at-a-distance activities whose line it crosses.
    passes: frozenset[str] = frozenset()
    #: The sides of people it passes within 1 m ("<human id> front", "... left", ...).
    sides: frozenset[str] = frozenset()

    @property
    def duration_s(self) -> float:
        return float(self.waypoints[-1, 3])


def endpoint_candidates(spec: EnvironmentSpec, world: CollisionWorld) -> FloatArray:
    """Sensible start and goal positions where the footprint fits -> (P, 2)."""
    r = INSCRIBED_RADIUS_M
    spots: list[FloatArray] = []
    for obj in spec.objects:
        facing = np.array([math.cos(obj.pose.theta), math.sin(obj.pose.theta)])
        side = np.array([-facing[1], facing[0]])
        if obj.type is ObjectType.door:
            spots.append(obj.pose.xy + facing * (r + 0.12))
        elif obj.obstacle:
            ahead = obj.depth / 2 + r + 0.15
            spots.append(obj.pose.xy + facing * ahead)
            for s in (-1, 1):
                spots.append(obj.pose.xy + side * s * (obj.width / 2 + r + 0.15))
    polygon = spec.room.polygon
    centroid = polygon.mean(axis=0)
    for corner in polygon:
        inward = centroid - corner
        spots.append(corner + inward / np.linalg.norm(inward) * (r * math.sqrt(2) + 0.15))
    spots.extend(_open_floor(world, r + 0.1, OPEN_FLOOR_SPOTS))
    points = np.array(spots).reshape(-1, 2)
    ok = world.clearance_at(points) >= r
    points = points[ok]
    # The square must fit at some heading there, not only the disk.
    fits = np.zeros(len(points), dtype=bool)
    for heading in np.radians([0.0, 15.0, 30.0, 45.0, 60.0, 75.0]):
        poses = np.column_stack([points, np.full(len(points), heading)])
        fits |= ~world.footprint_collisions(poses)
    return _dedupe(points[fits], 0.3)


#: Extra endpoints on open floor, spread out (farthest-point), so that sparse rooms
#: still offer enough start/goal pairs.
OPEN_FLOOR_SPOTS = 6


def _open_floor(world: CollisionWorld, clearance: float, n: int) -> list[FloatArray]:
    rows, cols = np.nonzero(world.clearance >= clearance)
    if len(rows) == 0:
        return []
    cells = np.column_stack([cols, rows]) * GRID_RESOLUTION_M + world.origin
    cells = cells[:: max(1, len(cells) // 2000)]
    chosen = [cells[len(cells) // 2]]
    nearest = np.linalg.norm(cells - chosen[0], axis=1)
    while len(chosen) < n:
        pick = int(np.argmax(nearest))
        if nearest[pick] < 0.5:
            break
        chosen.append(cells[pick])
        nearest = np.minimum(nearest, np.linalg.norm(cells - cells[pick], axis=1))
    return chosen


def _dedupe(points: FloatArray, min_gap: float) -> FloatArray:
    kept: list[FloatArray] = []
    for p in points:
        if all(np.linalg.norm(p - q) >= min_gap for q in kept):
            kept.append(p)
    return np.array(kept).reshape(-1, 2)


def _finish(
    legs: Sequence[FloatArray],
    world: CollisionWorld,
    config: SamplerConfig,
    rng: np.random.Generator,
    *,
    radius: float = INSCRIBED_RADIUS_M,
) -> FloatArray | None:
    """Shortcut, smooth, resample, assign headings and time raw planner legs, each (K, 2),
    the end of one the start of the next -> (T, 4), or ``None`` if too long or blocked.

    Each leg is shortcut and smoothed on its own: both keep a leg's ends, so the
    points where legs meet (a close pass's via point) stay on the path. Shortcuts
    keep ``radius`` of clearance.
    """
    r = radius
    smoothed = [paths.smooth_corners(paths.shortcut(leg, world, r, rng), world, r) for leg in legs]
    smooth = np.vstack([smoothed[0], *(leg[1:] for leg in smoothed[1:])])
    if paths.path_length(smooth) > config.max_duration_s * config.speed_mps:
        return None
    stations = paths.arc_stations(smooth, config.spacing_m)
    points = paths.resample(smooth, config.spacing_m)
    headings = paths.assign_headings(points, world)
    if headings is None:
        return None
    return np.round(paths.timed_waypoints(points, headings, stations, config.speed_mps), 4)


def _activity_disks(spec: EnvironmentSpec) -> FloatArray:
    """Obstacles that make the planner go around people and what they attend to -> (K, 3)."""
    disks = [(h.pose.x, h.pose.y, paths.PERSONAL_SPACE_M) for h in spec.humans]
    for activity in spec.activities:
        if activity.type.at_a_distance:
            h = spec.humans_by_id[activity.human].pose.xy
            o = spec.target_position(activity)
            for f in (0.33, 0.66):
                p = h + (o - h) * f
                disks.append((p[0], p[1], 0.2))
    return np.array(disks, dtype=float).reshape(-1, 3)


def iter_candidates(
    spec: EnvironmentSpec, config: SamplerConfig, rng: np.random.Generator
) -> Iterator[SampledTrajectory]:
    """Feasible, timed trajectories through ``spec``, lazily (see the module docstring)."""
    world = CollisionWorld.from_spec(spec)
    avoiding = world.with_disks(_activity_disks(spec))
    ends = endpoint_candidates(spec, world)
    labels = world.components(INSCRIBED_RADIUS_M)
    region = world.component_of(labels, ends)
    pairs = [
        (i, j)
        for i in range(len(ends))
        for j in range(len(ends))
        if i != j
        and region[i] == region[j]
        and config.min_separation_m <= np.linalg.norm(ends[i] - ends[j]) <= config.max_separation_m
    ]
    # The second round only runs if the caller still wants more: obstacles are then
    # dropped at random points of the previous path instead of its midpoint.
    for round_ in range(2):
        for index in rng.permutation(len(pairs)):
            i, j = pairs[int(index)]
            yield from _pair_candidates(
                spec,
                world,
                avoiding if round_ == 0 else None,
                ends[i],
                ends[j],
                config,
                rng,
                drop_at_random=round_ == 1,
            )


def _pair_candidates(
    spec: EnvironmentSpec,
    world: CollisionWorld,
    avoiding: CollisionWorld | None,
    start: FloatArray,
    goal: FloatArray,
    config: SamplerConfig,
    rng: np.random.Generator,
    *,
    drop_at_random: bool,
) -> Iterator[SampledTrajectory]:
    """The plain path between two endpoints, then its re-plans around activities and drops."""
    drops: list[tuple[float, float, float]] = []
    for variant in range(config.replans_per_pair + 2):
        if variant == 0:
            base = world
        elif variant == 1:
            if avoiding is None:
                continue
            base = avoiding
        else:
            base = world.with_disks(np.array(drops))
        if variant > 0:
            a, b = base.component_of(base.components(INSCRIBED_RADIUS_M), np.stack([start, goal]))
            if a == 0 or a != b:
                continue  # the added obstacles cut this pair apart
        raw = plan_path(
            base, start, goal, radius=INSCRIBED_RADIUS_M, seed=int(rng.integers(1, 2**31 - 1))
        )
        if raw is None:
            if variant == 0:
                return
            continue
        waypoints = _finish([raw], base, config, rng)
        if waypoints is None:
            continue
        yield _trajectory(waypoints, spec)
        at = rng.uniform(0.25, 0.75) if drop_at_random else 0.5
        middle = waypoints[int(at * (len(waypoints) - 1))]
        drops.append((float(middle[0]), float(middle[1]), config.drop_radius_m))


def _trajectory(
    waypoints: FloatArray, spec: EnvironmentSpec, close_pass: str | None = None
) -> SampledTrajectory:
    """A finished (T, 4) path with what it does to the room's people."""
    return SampledTrajectory(
        waypoints,
        paths.cuts_through_activity(waypoints, spec),
        paths.path_length(waypoints),
        close_pass,
        close_passes.passed_by(waypoints, spec),
        close_passes.sides_passed(waypoints, spec),
    )


def iter_close_passes(
    spec: EnvironmentSpec, config: SamplerConfig, rng: np.random.Generator
) -> Iterator[SampledTrajectory]:
    """Trajectories planned through each of the room's via points (module docstring, 3)."""
    world = CollisionWorld.from_spec(spec)
    radius = INSCRIBED_RADIUS_M + close_passes.VIA_MARGIN_M
    ends = endpoint_candidates(spec, world)
    ends = ends[world.clearance_at(ends) >= radius]
    labels = world.components(radius)
    region = world.component_of(labels, ends)
    max_length_m = config.max_duration_s * config.speed_mps
    for via in close_passes.via_points(spec, world):
        here = world.component_of(labels, via.xy[None])[0]
        joinable = np.flatnonzero(region == here)
        if here == 0 or len(joinable) < 2:
            continue
        pairs = np.array(list(itertools.combinations(joinable, 2)), dtype=np.int64)
        through = close_passes.endpoint_pairs_through(via, ends, pairs, max_length_m)
        # The best pair usually works; a second try covers a planner miss or a long path.
        for i, j in through[:2]:
            waypoints = _plan_through(world, ends[i], via.xy, ends[j], config, rng, radius)
            if waypoints is not None:
                yield _trajectory(waypoints, spec, via.label)
                break


def _plan_through(
    world: CollisionWorld,
    start: FloatArray,
    via: FloatArray,
    goal: FloatArray,
    config: SamplerConfig,
    rng: np.random.Generator,
    radius: float,
) -> FloatArray | None:
    """A finished path start -> via -> goal, each (2,), keeping ``radius`` of clearance
    -> (T, 4), or ``None``."""
    legs = []
    for a, b in ((start, via), (via, goal)):
        seed = int(rng.integers(1, 2**31 - 1))
        leg = plan_path(world, a, b, radius=radius, seed=seed)
        if leg is None:
            return None
        legs.append(leg)
    return _finish(legs, world, config, rng, radius=radius)


def sample_trajectories(
    spec: EnvironmentSpec, rng: np.random.Generator, config: SamplerConfig | None = None
) -> list[SampledTrajectory]:
    """``config.n_trajectories`` diverse trajectories through ``spec``.

    Candidates are drawn in batches until the selection is full or the room has
    no more to give (then fewer are returned).
    """
    config = config or SamplerConfig()
    n = config.n_trajectories
    budget = int(n * config.candidate_factor)
    source = iter_candidates(spec, config, rng)
    candidates = list(itertools.islice(source, budget))
    if config.close_passes:
        candidates.extend(itertools.islice(iter_close_passes(spec, config, rng), budget))

    def select() -> list[SampledTrajectory]:
        return select_diverse(
            candidates, n, config.min_distance_m, rng, close_pass_share=config.close_pass_share
        )

    selected = select()
    while len(selected) < n:
        more = list(itertools.islice(source, n))
        if not more:
            break
        candidates.extend(more)
        selected = select()
    return selected


def is_navigable(spec: EnvironmentSpec, *, min_endpoints: int = 8) -> bool:
    """Whether the robot can get around enough of ``spec`` to make a varied trajectory set:
    at least ``min_endpoints`` start/goal spots in one connected region."""
    world = CollisionWorld.from_spec(spec)
    ends = endpoint_candidates(spec, world)
    if len(ends) < min_endpoints:
        return False
    region = world.component_of(world.components(INSCRIBED_RADIUS_M), ends)
    return int(np.bincount(region).max()) >= min_endpoints
