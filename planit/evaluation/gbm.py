"""GBM: a gradient-boosted classifier of bad waypoints, a learned baseline beyond the paper.

It asks whether PlanIt's structure (activities, their frames, von Mises and
Beta densities) earns its keep against a flexible learner that sees the same
labels and similar geometry but assumes nothing about how people are annoyed.

- *Training data*, from the labelled trajectories of the training rooms: each
  segment contributes the waypoints :func:`planit.affordance.training.segment_waypoints`
  picks (at most ``k`` evenly spaced ones, the same ``k`` as EM), labelled 1 if
  the segment is bad and 0 if it is neutral or good. Neutral and good segments
  use the same ``k`` as bad ones, so a long good stretch weighs no more than a
  long bad one.
- *Features* of a waypoint (:data:`FEATURES`, fixed length): for each of the
  :data:`NEAREST_HUMANS` nearest people, the position in that person's frame
  (x along where they face, y to their left), the distance, and which activity
  types they take part in (multi-hot: none, one or several); then the distance
  to the nearest human-target segment of an at-a-distance activity and the
  position d̄ along it (0 at the human, 1 at the target, unclipped); then the
  nearest-object distance (:func:`baselines.nearest_object_distance`). What a
  room lacks (a second person, any at-a-distance activity) is NaN, which the
  classifier handles as missing.
- *Model*: scikit-learn's ``HistGradientBoostingClassifier`` (:data:`GBM_PARAMS`,
  seeded); a trajectory's cost is the highest P(bad) over its waypoints, as
  PlanIt (max) scores a trajectory by its worst waypoint.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from sklearn.ensemble import HistGradientBoostingClassifier
from threadpoolctl import threadpool_limits

from planit.affordance.densities import FloatArray
from planit.affordance.params import TYPE_INDEX
from planit.affordance.training import segment_waypoints
from planit.evaluation.baselines import nearest_object_distance
from planit.segments import Segment
from planit.world.spec import EnvironmentSpec
from planit.world.vocabulary import ActivityType

#: How many of the nearest people a waypoint's features describe.
NEAREST_HUMANS = 2
#: Distances are capped here (metres): an empty room has no nearest object at all.
FAR_M = 10.0
#: OpenMP threads for fitting and predicting. One: on a machine whose cores are busy, the
#: booster's per-split thread synchronisation cost 10x the work (measured on 2 shared
#: cores: 25 s against 3.5 s for one fold of the 122-room set), and evaluation runs
#: several other things at once anyway.
GBM_THREADS = 1
#: The classifier's settings: no early stopping, so no random validation split.
GBM_PARAMS: dict[str, Any] = {
    "max_iter": 100,
    "learning_rate": 0.1,
    "max_leaf_nodes": 31,
    "min_samples_leaf": 20,
    "early_stopping": False,
}

FEATURES: tuple[str, ...] = (
    *(
        name
        for h in range(1, NEAREST_HUMANS + 1)
        for name in (
            f"person {h}: x in their frame (m)",
            f"person {h}: y in their frame (m)",
            f"person {h}: distance (m)",
            *(f"person {h}: {kind.value}" for kind in ActivityType),
        )
    ),
    "distance to the nearest human-target segment (m)",
    "d̄ along that segment",
    "nearest-object distance (m)",
)
_PER_HUMAN = 3 + len(ActivityType)


def _humans(spec: EnvironmentSpec) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Positions (H, 2), facings (H,) and multi-hot activity types (H, 6) of the room's people."""
    index = {h.id: i for i, h in enumerate(spec.humans)}
    kinds = np.zeros((len(spec.humans), len(ActivityType)))
    for a in spec.activities:
        kinds[index[a.human], TYPE_INDEX[a.type]] = 1.0
    xy = np.array([h.pose.xy for h in spec.humans]).reshape(-1, 2)
    theta = np.array([h.pose.theta for h in spec.humans], dtype=float)
    return xy, theta, kinds


def _human_features(points: FloatArray, spec: EnvironmentSpec) -> FloatArray:
    """(N, NEAREST_HUMANS * 9): local x, y, distance and activity types of the nearest people."""
    xy, theta, kinds = _humans(spec)
    out = np.full((len(points), NEAREST_HUMANS, _PER_HUMAN), np.nan)
    if len(xy):
        offset = points[:, None, :] - xy[None]  # (N, H, 2)
        distance = np.hypot(offset[..., 0], offset[..., 1])  # (N, H)
        cos, sin = np.cos(theta), np.sin(theta)
        local_x = offset[..., 0] * cos + offset[..., 1] * sin
        local_y = -offset[..., 0] * sin + offset[..., 1] * cos
        nearest = np.argsort(distance, axis=1, kind="stable")[:, :NEAREST_HUMANS]  # (N, n)
        rows = np.arange(len(points))[:, None]
        n = nearest.shape[1]
        out[:, :n, 0] = local_x[rows, nearest]
        out[:, :n, 1] = local_y[rows, nearest]
        out[:, :n, 2] = distance[rows, nearest]
        out[:, :n, 3:] = kinds[nearest]
    return out.reshape(len(points), -1)


def _edge_features(points: FloatArray, spec: EnvironmentSpec) -> FloatArray:
    """(N, 2): distance to the nearest at-a-distance human-target segment, and d̄ along it."""
    far = [a for a in spec.activities if a.type.at_a_distance]
    if not far:
        return np.full((len(points), 2), np.nan)
    p = np.array([spec.humans_by_id[a.human].pose.xy for a in far])  # (A, 2)
    q = np.array([spec.target_position(a) for a in far])
    u = q - p
    along = ((points[:, None, :] - p[None]) * u[None]).sum(-1) / np.maximum(
        (u * u).sum(-1), 1e-12
    )  # (N, A), d̄ unclipped
    foot = p[None] + np.clip(along, 0.0, 1.0)[..., None] * u[None]
    distance = np.linalg.norm(points[:, None, :] - foot, axis=-1)
    nearest = distance.argmin(axis=1)
    rows = np.arange(len(points))
    return np.stack([distance[rows, nearest], along[rows, nearest]], axis=1)


def waypoint_features(points: FloatArray, spec: EnvironmentSpec) -> FloatArray:
    """Features (N, len(FEATURES)) of positions ``[x, y, …]`` (N, >=2) in the room ``spec``."""
    xy = np.asarray(points, dtype=float)[:, :2]
    clearance = np.minimum(nearest_object_distance(xy, spec), FAR_M)
    return np.concatenate(
        [_human_features(xy, spec), _edge_features(xy, spec), clearance[:, None]], axis=1
    )


@dataclass(frozen=True)
class GBMModel:
    """The fitted classifier, or the share of bad waypoints when training saw one class only."""

    classifier: HistGradientBoostingClassifier | None
    bad_share: float

    def bad_probability(self, features: FloatArray) -> FloatArray:
        """P(bad) (N,) of waypoints with ``features`` (N, len(FEATURES))."""
        if self.classifier is None:
            return np.full(len(features), self.bad_share)
        with threadpool_limits(GBM_THREADS, user_api="openmp"):
            p = self.classifier.predict_proba(features)[:, 1]
        return np.asarray(p, dtype=float)

    def trajectory_costs(
        self, trajectories: Sequence[FloatArray], spec: EnvironmentSpec
    ) -> list[float]:
        """The highest P(bad) over each trajectory's waypoints (T_i, >=2): one prediction call."""
        if not trajectories:
            return []
        points = np.concatenate([np.asarray(w, dtype=float)[:, :2] for w in trajectories])
        p = self.bad_probability(waypoint_features(points, spec))
        ends = np.cumsum([len(w) for w in trajectories])[:-1]
        return [float(part.max()) for part in np.split(p, ends)]


#: One room's labelled trajectories, for training: (spec, [(waypoints (T, 4), [segments])]).
RoomLabels = tuple[EnvironmentSpec, Sequence[tuple[FloatArray, Sequence[Segment]]]]


def training_data(rooms: Sequence[RoomLabels], k: int) -> tuple[FloatArray, FloatArray]:
    """Features (N, len(FEATURES)) and labels (N,) (1 bad, 0 neutral or good) of the rooms."""
    features, labels = [], []
    for spec, labelled in rooms:
        parts, part_labels = [], []
        for waypoints, segments in labelled:
            for s in segments:
                points = segment_waypoints(waypoints, s.start_s, s.end_s, k)
                parts.append(points)
                part_labels.append(np.full(len(points), float(s.label == "bad")))
        if parts:
            features.append(waypoint_features(np.concatenate(parts), spec))
            labels.append(np.concatenate(part_labels))
    if not features:
        return np.zeros((0, len(FEATURES))), np.zeros(0)
    return np.concatenate(features), np.concatenate(labels)


def train_gbm(rooms: Sequence[RoomLabels], *, k: int, seed: int) -> GBMModel:
    """The classifier fitted on the segments of ``rooms`` (see the module docstring)."""
    x, y = training_data(rooms, k)
    share = float(y.mean()) if len(y) else 0.0
    if len(np.unique(y)) < 2:
        return GBMModel(None, share)
    # A feature no training room has (a second person, a line of sight) is all missing, which
    # scikit-learn's binning rejects; constant, it is simply never split on.
    x = np.where(np.isnan(x).all(axis=0), 0.0, x)
    classifier = HistGradientBoostingClassifier(random_state=seed, **GBM_PARAMS)
    with threadpool_limits(GBM_THREADS, user_api="openmp"):
        classifier.fit(x, y)
    return GBMModel(classifier, share)
