"""The paper's baselines (Table I), as costs of a trajectory in a room: lower is better.

- **Chance**: a uniform random number in [0, 1].
- **MCP** (after Sisbot et al.): minus the RMS over waypoints of the distance to
  the nearest object; more clearance, lower cost.
- **MCC** (after Mainprice et al.): the mean over waypoints of
  ψ = exp(-d) where the nearest-object distance d < 1 m, else 0.
- **HIC**: the number of interference events with human activities, under the
  hand-written rules below.
- **HICMCC**: HIC x MCC.
- **TPP** (Jain et al. 2013): a linear cost wᵀφ(T) over :data:`TPP_FEATURES`,
  trained by the preference perceptron on ordered pairs (:func:`train_tpp`).

"Objects" are the room's obstacles (furniture and devices; doors, windows and
rugs are not) and its people; a person counts from the edge of their body
(centre distance minus their radius).

HIC's rules, each counted once per entry (a run of consecutive waypoints):

1. *Personal space*: the robot's centre comes within ``PERSONAL_SPACE_M`` of a
   person's centre.
2. *Line of sight*: a step of the path crosses the segment from a person to the
   target of their at-a-distance activity (walking, watching, interacting).
3. *Behind the back*: the robot is within ``BEHIND_M`` of a sitting or working
   person and behind them (more than 90 degrees from where they face).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planit.affordance.densities import FloatArray
from planit.world import geometry
from planit.world.spec import EnvironmentSpec, object_distances
from planit.world.vocabulary import ActivityType, Posture

#: HIC rule 1: closer than this to a person's centre is in their personal space (Hall's
#: personal distance starts at about 0.45 m from the body; 0.8 m from the centre).
PERSONAL_SPACE_M = 0.8
#: HIC rule 3: how close behind a seated or working person counts.
BEHIND_M = 1.2
#: MCC: beyond this nearest-object distance a waypoint costs nothing.
MCC_RANGE_M = 1.0


def nearest_object_distance(points: FloatArray, spec: EnvironmentSpec) -> FloatArray:
    """Distance (N,) from each point (N, 2) to the nearest obstacle or person; 0 inside one."""
    best = np.full(len(points), np.inf)
    for obj in spec.objects:
        if obj.obstacle:
            best = np.minimum(best, object_distances(obj, points))
    for human in spec.humans:
        centre = np.hypot(*(points - human.pose.xy).T)
        best = np.minimum(best, np.maximum(centre - human.radius, 0.0))
    return best


def chance_cost(rng: np.random.Generator) -> float:
    return float(rng.uniform(0.0, 1.0))


def mcp_cost(waypoints: FloatArray, spec: EnvironmentSpec) -> float:
    """Minus the RMS nearest-object distance over the waypoints ``[x, y, …]`` (T, >=2)."""
    d = nearest_object_distance(np.asarray(waypoints)[:, :2], spec)
    return -float(np.sqrt(np.mean(np.minimum(d, 1e3) ** 2)))


def mcc_cost(waypoints: FloatArray, spec: EnvironmentSpec) -> float:
    """Mean over waypoints of exp(-d) for d < 1 m (else 0), d the nearest-object distance."""
    d = nearest_object_distance(np.asarray(waypoints)[:, :2], spec)
    return float(np.mean(np.where(d < MCC_RANGE_M, np.exp(-d), 0.0)))


def _entries(flags: np.ndarray) -> int:
    """How many runs of True there are in a boolean sequence."""
    f = np.asarray(flags, dtype=bool)
    return int(f[0]) + int(np.count_nonzero(f[1:] & ~f[:-1])) if len(f) else 0


@dataclass(frozen=True)
class Interference:
    """HIC's three counts for one trajectory."""

    personal_space: int
    line_of_sight: int
    behind: int

    @property
    def total(self) -> int:
        return self.personal_space + self.line_of_sight + self.behind


def interference(waypoints: FloatArray, spec: EnvironmentSpec) -> Interference:
    """HIC's interference events of a trajectory (rules in the module docstring)."""
    xy = np.asarray(waypoints, dtype=float)[:, :2]
    personal = behind = crossings = 0
    for human in spec.humans:
        offset = xy - human.pose.xy
        distance = np.hypot(offset[:, 0], offset[:, 1])
        personal += _entries(distance < PERSONAL_SPACE_M)
        facing = np.array([np.cos(human.pose.theta), np.sin(human.pose.theta)])
        busy = human.posture is Posture.sitting or any(
            a.human == human.id and a.type is ActivityType.working for a in spec.activities
        )
        if busy:
            behind += _entries((distance < BEHIND_M) & (offset @ facing < 0.0))
    if len(xy) >= 2:
        for activity in spec.activities:
            if not activity.type.at_a_distance:
                continue
            p = spec.humans_by_id[activity.human].pose.xy
            q = spec.target_position(activity)
            crossed = geometry.segments_cross(xy[:-1], xy[1:], p[None], q[None])
            crossings += int(np.count_nonzero(crossed))
    return Interference(personal, crossings, behind)


def hic_cost(waypoints: FloatArray, spec: EnvironmentSpec) -> float:
    return float(interference(waypoints, spec).total)


def hicmcc_cost(waypoints: FloatArray, spec: EnvironmentSpec) -> float:
    return hic_cost(waypoints, spec) * mcc_cost(waypoints, spec)


#: TPP's trajectory features φ(T), in this order.
TPP_FEATURES: tuple[str, ...] = (
    "mean nearest-object distance (m)",
    "min nearest-object distance (m)",
    "share of waypoints within 1 m of an object",
    "MCC cost",
    "personal-space entries",
    "line-of-sight crossings",
    "behind-the-back entries",
    "path length (m)",
)


def tpp_features(waypoints: FloatArray, spec: EnvironmentSpec) -> FloatArray:
    """φ(T), shape (8,): see :data:`TPP_FEATURES`."""
    w = np.asarray(waypoints, dtype=float)
    d = np.minimum(nearest_object_distance(w[:, :2], spec), 10.0)
    events = interference(w, spec)
    length = float(np.hypot(*np.diff(w[:, :2], axis=0).T).sum()) if len(w) > 1 else 0.0
    return np.array(
        [
            d.mean(),
            d.min(),
            float(np.mean(d < MCC_RANGE_M)),
            mcc_cost(w, spec),
            events.personal_space,
            events.line_of_sight,
            events.behind,
            length,
        ],
        dtype=float,
    )


@dataclass(frozen=True)
class TPPModel:
    """w and the feature standardisation it was trained with; cost = wᵀ(φ - mean)/scale."""

    weights: FloatArray
    mean: FloatArray
    scale: FloatArray

    def cost(self, features: FloatArray) -> float:
        return float(self.weights @ ((np.asarray(features) - self.mean) / self.scale))


def train_tpp(
    features: Sequence[FloatArray],
    pairs: Sequence[tuple[int, int]],
    *,
    epochs: int = 20,
    rng: np.random.Generator,
) -> TPPModel:
    """The (averaged) preference perceptron on ordered pairs ``(better, worse)`` of ``features``.

    Whenever the current w gives the worse trajectory a cost no higher than the
    better one, w moves by φ(worse) - φ(better); the returned w is the average
    over all steps (the averaged perceptron, less sensitive to the pair order).
    """
    phi = np.asarray(features, dtype=float)
    mean = phi.mean(axis=0)
    scale = np.where(phi.std(axis=0) > 1e-12, phi.std(axis=0), 1.0)
    z = (phi - mean) / scale
    w = np.zeros(phi.shape[1])
    total = np.zeros_like(w)
    steps = 0
    order = np.asarray(pairs, dtype=int).reshape(-1, 2)
    for _ in range(epochs):
        for better, worse in order[rng.permutation(len(order))]:
            if w @ z[worse] <= w @ z[better]:
                w = w + (z[worse] - z[better])
            total += w
            steps += 1
    return TPPModel(total / max(steps, 1), mean, scale)
