"""The paper's evaluation protocols over labelled trajectories (PLANIT_MODEL.md, "Metrics").

- *Within category*: the rooms of one category in ``folds`` folds; each fold is
  scored by a model trained on the other folds' rooms (bedrooms -> new
  bedrooms, living rooms -> new living rooms).
- *Cross category*: trained on every room of one category, scored on the other.
- *Learning curve*: within category, training on only the first m annotators'
  labels of each trajectory, for m = 1, 2, …, over several seeds.

Metrics are computed per test room and averaged over rooms (with standard
errors). Ground truth is each trajectory's aggregated score from *all* its
labels, whatever the training used.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np

from planit.affordance.densities import FloatArray
from planit.affordance.em import EMConfig, fit, training_set
from planit.affordance.features import Instances, instances_of
from planit.affordance.params import AffordanceParams
from planit.affordance.training import WAYPOINTS_PER_SEGMENT, segment_waypoints
from planit.dataset import Dataset
from planit.evaluation import baselines
from planit.evaluation.learned import AGGREGATIONS, trajectory_cost
from planit.evaluation.metrics import Summary, evaluate
from planit.evaluation.scores import Aggregate, aggregate_scores, annotator_score
from planit.segments import Segment
from planit.world import geometry
from planit.world.spec import EnvironmentSpec

BASELINES: tuple[str, ...] = ("chance", "mcp", "mcc", "hic", "hicmcc", "tpp")
LEARNED: tuple[str, ...] = tuple(f"planit-{how}" for how in AGGREGATIONS)
CATEGORIES: tuple[str, ...] = ("bedroom", "living_room")


@dataclass(frozen=True)
class Labelled:
    """One trajectory with every annotator's segments: ``labels`` is [(annotator, segments)]."""

    id: str
    environment_id: str
    waypoints: FloatArray
    labels: list[tuple[str, list[Segment]]]


@dataclass
class Room:
    spec: EnvironmentSpec
    trajectories: list[Labelled] = field(default_factory=list)

    @property
    def id(self) -> str:
        return self.spec.id

    @property
    def category(self) -> str:
        return self.spec.category

    @property
    def instances(self) -> Instances:
        return instances_of(self.spec)


def group_rooms(specs: Sequence[EnvironmentSpec], trajectories: Sequence[Labelled]) -> list[Room]:
    """Rooms with their labelled trajectories; rooms without any are left out."""
    rooms = {s.id: Room(s) for s in specs}
    for t in trajectories:
        if t.labels:
            rooms[t.environment_id].trajectories.append(t)
    return [r for r in rooms.values() if r.trajectories]


def truth(t: Labelled, how: Aggregate = "median") -> float:
    return aggregate_scores([annotator_score(segs) for _, segs in t.labels], how)


@dataclass(frozen=True)
class Settings:
    """What a run of the protocols uses; recorded in the report."""

    folds: int = 5
    k: int = WAYPOINTS_PER_SEGMENT
    aggregate: Aggregate = "median"
    em: EMConfig = field(default_factory=lambda: EMConfig(n_restarts=2))
    seed: int = 0
    #: Beyond the paper: the uniform background component (EMConfig.background). On by
    #: default because it measured better at 0, 10 and 30 % spammers (docs/evaluation.md).
    background: bool = True
    #: Beyond the paper: weight each annotator's waypoints by their reliability.
    reliability_weights: bool = False
    #: Beyond the paper: every person's presence as a seventh component (docs/learning.md).
    presence: bool = False


def annotator_reliability(rooms: Sequence[Room], how: Aggregate = "median") -> dict[str, float]:
    """Each annotator's agreement with the others, in [0, 1].

    For every trajectory an annotator labelled alongside others: 1 - |their
    score - the others' aggregate| / 4 (scores run 1 to 5), averaged. Annotators
    who never labelled alongside anyone get 0.5. (A stand-in for gold-task
    reliability, which simulated crowds do not have.)
    """
    agreement: dict[str, list[float]] = {}
    for room in rooms:
        for t in room.trajectories:
            scores = [(a, annotator_score(segs)) for a, segs in t.labels]
            for i, (annotator, score) in enumerate(scores):
                others = [s for j, (_, s) in enumerate(scores) if j != i]
                if others:
                    gap = abs(score - aggregate_scores(others, how)) / 4.0
                    agreement.setdefault(annotator, []).append(1.0 - gap)
    return {a: float(np.mean(v)) for a, v in agreement.items()}


def fit_rooms(
    rooms: Sequence[Room], settings: Settings, *, annotators: int | None = None, seed: int = 0
) -> AffordanceParams:
    """EM on the bad segments of ``rooms`` (only the first ``annotators`` labels of each)."""
    reliability = (
        annotator_reliability(rooms, settings.aggregate) if settings.reliability_weights else {}
    )
    data, areas, weights = [], [], []
    for room in rooms:
        parts, part_weights = [], []
        for t in room.trajectories:
            for annotator, segments in t.labels[:annotators]:
                for s in segments:
                    if s.label == "bad":
                        points = segment_waypoints(t.waypoints, s.start_s, s.end_s, settings.k)
                        parts.append(points)
                        part_weights.append(np.full(len(points), reliability.get(annotator, 0.5)))
        if parts:
            data.append(
                (np.concatenate(parts), instances_of(room.spec, presence=settings.presence))
            )
            areas.append(geometry.polygon_area(room.spec.room.polygon))
            weights.append(np.concatenate(part_weights))
    training = training_set(
        data,
        areas=areas if settings.background else None,
        weights=weights if settings.reliability_weights else None,
    )
    config = replace(settings.em, background=settings.background)
    return fit(training, np.random.default_rng(seed), config).params


@dataclass
class Scorers:
    """Everything trained on the training rooms that the costs need."""

    params: AffordanceParams
    tpp: baselines.TPPModel | None
    rng: np.random.Generator

    def _tpp(self) -> baselines.TPPModel:
        if self.tpp is None:
            raise ValueError("TPP was not trained: pass with_tpp=True to train()")
        return self.tpp

    def costs(self, method: str, room: Room) -> list[float]:
        """The cost by ``method`` (one of BASELINES or LEARNED) of each trajectory of ``room``."""
        spec = room.spec
        instances = instances_of(spec, presence=self.params.presence)
        by_method: dict[str, Callable[[FloatArray], float]] = {
            "chance": lambda _w: baselines.chance_cost(self.rng),
            "mcp": lambda w: baselines.mcp_cost(w, spec),
            "mcc": lambda w: baselines.mcc_cost(w, spec),
            "hic": lambda w: baselines.hic_cost(w, spec),
            "hicmcc": lambda w: baselines.hicmcc_cost(w, spec),
            "tpp": lambda w: self._tpp().cost(baselines.tpp_features(w, spec)),
        }
        for how in AGGREGATIONS:
            by_method[f"planit-{how}"] = partial(
                trajectory_cost,
                instances=instances,
                params=self.params,
                how=how,
                area=geometry.polygon_area(spec.room.polygon),
            )
        cost = by_method[method]
        return [cost(t.waypoints) for t in room.trajectories]


def train_tpp_on(
    rooms: Sequence[Room], settings: Settings, rng: np.random.Generator
) -> baselines.TPPModel:
    """TPP on ordered pairs (better, worse) of trajectories within each training room."""
    features: list[FloatArray] = []
    pairs: list[tuple[int, int]] = []
    for room in rooms:
        start = len(features)
        scores = [truth(t, settings.aggregate) for t in room.trajectories]
        features += [baselines.tpp_features(t.waypoints, room.spec) for t in room.trajectories]
        for i, si in enumerate(scores):
            for j, sj in enumerate(scores):
                if si > sj:
                    pairs.append((start + i, start + j))
    return baselines.train_tpp(features, pairs, rng=rng)


def train(
    rooms: Sequence[Room],
    settings: Settings,
    *,
    annotators: int | None = None,
    seed: int = 0,
    with_tpp: bool = True,
) -> Scorers:
    """The learned model and (when asked for) TPP, trained on ``rooms``."""
    rng = np.random.default_rng(seed)
    return Scorers(
        fit_rooms(rooms, settings, annotators=annotators, seed=seed),
        train_tpp_on(rooms, settings, rng) if with_tpp else None,
        rng,
    )


Groups = dict[str, list[tuple[list[float], list[float]]]]


def _score(
    scorers: Scorers,
    test: Sequence[Room],
    methods: Sequence[str],
    settings: Settings,
    groups: Groups,
) -> None:
    for room in test:
        scores = [truth(t, settings.aggregate) for t in room.trajectories]
        for m in methods:
            groups.setdefault(m, []).append((scorers.costs(m, room), scores))


def folds_of(rooms: Sequence[Room], n: int, rng: np.random.Generator) -> list[list[Room]]:
    order = rng.permutation(len(rooms))
    return [[rooms[i] for i in order[f::n]] for f in range(min(n, len(rooms)))]


def within_category(
    rooms: Sequence[Room],
    category: str,
    settings: Settings,
    *,
    methods: Sequence[str] = BASELINES + LEARNED,
    annotators: int | None = None,
    seed: int = 0,
    tick: Callable[[], None] | None = None,
) -> dict[str, dict[str, Summary]]:
    """Cross-validated metrics per method on the rooms of ``category``."""
    mine = [r for r in rooms if r.category == category]
    groups: Groups = {}
    folds = folds_of(mine, settings.folds, np.random.default_rng(seed))
    for f, test in enumerate(folds):
        training = [r for g, fold in enumerate(folds) if g != f for r in fold]
        _score(
            train(
                training, settings, annotators=annotators, seed=seed + f, with_tpp="tpp" in methods
            ),
            test,
            methods,
            settings,
            groups,
        )
        if tick:
            tick()
    return {m: evaluate(g) for m, g in groups.items()}


def cross_category(
    rooms: Sequence[Room],
    train_category: str,
    test_category: str,
    settings: Settings,
    *,
    methods: Sequence[str] = LEARNED,
    seed: int = 0,
) -> dict[str, dict[str, Summary]]:
    """Metrics on ``test_category`` rooms of methods trained on all ``train_category`` rooms."""
    training = [r for r in rooms if r.category == train_category]
    test = [r for r in rooms if r.category == test_category]
    groups: Groups = {}
    scorers = train(training, settings, seed=seed, with_tpp="tpp" in methods)
    _score(scorers, test, methods, settings, groups)
    return {m: evaluate(g) for m, g in groups.items()}


def learning_curve(
    rooms: Sequence[Room],
    category: str,
    settings: Settings,
    *,
    method: str = "planit-max",
    seeds: Sequence[int] = (0, 1),
    tick: Callable[[], None] | None = None,
) -> list[tuple[int, float, float]]:
    """(annotators used per trajectory, mean misclassification over seeds, sd over seeds)."""
    most = max((len(t.labels) for r in rooms for t in r.trajectories), default=0)
    curve = []
    for m in range(1, most + 1):
        rates = [
            within_category(rooms, category, settings, methods=[method], annotators=m, seed=s)[
                method
            ]["misclassification"].mean
            for s in seeds
        ]
        defined = [r for r in rates if np.isfinite(r)]  # a seed whose rooms all tie is n/a
        mean = float(np.mean(defined)) if defined else float("nan")
        sd = float(np.std(defined)) if defined else float("nan")
        curve.append((m, mean, sd))
        if tick:
            tick()
    return curve


def rooms_from_dataset(dataset: Dataset) -> list[Room]:
    """Rooms with their labelled trajectories from an exported dataset (labels not excluded)."""
    labels: dict[str, list[tuple[str, list[Segment]]]] = {}
    for label in sorted(dataset.labels, key=lambda r: (r.created_at, r.id)):
        if label.excluded:
            continue
        annotator = f"{label.annotator.source}:{label.annotator.external_id}"
        segments = [Segment(s.start_s, s.end_s, s.label) for s in label.segments]
        labels.setdefault(label.trajectory_id, []).append((annotator, segments))
    trajectories = [
        Labelled(t.id, t.environment_id, np.asarray(t.waypoints, dtype=float), labels[t.id])
        for t in dataset.trajectories
        if t.id in labels
    ]
    return group_rooms([e.spec for e in dataset.environments], trajectories)
