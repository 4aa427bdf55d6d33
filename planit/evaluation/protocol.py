"""The paper's evaluation protocols over labelled trajectories (PLANIT_MODEL.md, "Metrics").

- *Within category*: the rooms of one category in ``folds`` folds; each fold is
  scored by a model trained on the other folds' rooms (bedrooms -> new
  bedrooms, living rooms -> new living rooms).
- *Cross category*: trained on every room of one category, scored on the other.
- *With the other categories* (beyond the paper): within category's folds, each
  fold trained on the other folds' rooms and every room of the other categories,
  as the service's learn trains on every label.
- *Learning curve*: within category, in the same folds, each fold trained on
  only n of its training rooms' labels (n in :data:`LABEL_COUNTS`, drawn at
  random per seed, then all of them), for PlanIt (max) and GBM.

A within-category run refuses a category with fewer rooms than folds
(:class:`TooFewRooms`). Each method's per-room values are kept in its
:class:`Summary`, so two methods scored on the same rooms can be compared
paired (:func:`planit.evaluation.metrics.paired_difference`).

Metrics are computed per test room and averaged over rooms (with standard
errors). Ground truth is each trajectory's aggregated score from *all* its
labels, whatever the training used.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np

from planit.affordance import exposure
from planit.affordance.densities import FloatArray
from planit.affordance.em import EMConfig, fit, training_set
from planit.affordance.features import Instances, instances_of
from planit.affordance.params import AffordanceParams
from planit.affordance.priors import Prior
from planit.affordance.training import WAYPOINTS_PER_SEGMENT, segment_waypoints
from planit.dataset import Dataset
from planit.evaluation import baselines
from planit.evaluation.gbm import GBMModel, train_gbm
from planit.evaluation.learned import AGGREGATIONS, trajectory_cost
from planit.evaluation.metrics import Summary, evaluate
from planit.evaluation.scores import Aggregate, aggregate_scores, annotator_score
from planit.reliability import DEFAULT_WEIGHT, agreement_with_others, learning_weights
from planit.segments import Segment
from planit.world import geometry
from planit.world.spec import EnvironmentSpec

#: The paper's baselines (Table I), in its order.
BASELINES: tuple[str, ...] = ("chance", "mcp", "mcc", "hic", "hicmcc", "tpp")
#: The paper's baselines that learn nothing from labels, apart from chance.
HAND_MADE: tuple[str, ...] = ("mcp", "mcc", "hic", "hicmcc")
#: Learned baselines beyond the paper (:mod:`planit.evaluation.gbm`).
BEYOND_PAPER: tuple[str, ...] = ("gbm",)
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
    #: EM as the service runs it (PLANIT_LEARN_PRIOR_STRENGTH), with two starts.
    em: EMConfig = field(default_factory=lambda: EMConfig(n_restarts=2, prior=Prior(10.0)))
    seed: int = 0
    #: Beyond the paper: the uniform background component (EMConfig.background). On by
    #: default because it measured better at 0, 10 and 30 % spammers (docs/evaluation.md).
    background: bool = True
    #: Beyond the paper: weight each annotator's waypoints by their reliability.
    reliability_weights: bool = False
    #: Beyond the paper: every person's presence as a seventh component. On by default, as
    #: in the service, because it measured better on the proxemic crowd (docs/learning.md).
    presence: bool = True
    #: Beyond the paper: a corridor term for the at-a-distance types (docs/learning.md).
    corridor: bool = False
    #: Beyond the paper: the close-proximity terms as planar densities, VM · N(r) / r
    #: (EMConfig.planar_distance). On by default: without it EM moves sitting's,
    #: reaching's and presence's g out to 2 m or more as labels grow (docs/learning.md).
    planar_distance: bool = True
    #: Beyond the paper: refit as rates over where the robot was seen
    #: (:mod:`planit.affordance.exposure`), from the paper's mixture's fit. On by default, as
    #: in the service: it measured better on both crowds (docs/learning.md).
    exposure: bool = True


def annotator_reliability(rooms: Sequence[Room], how: Aggregate = "median") -> dict[str, float]:
    """Each annotator's agreement with the others, in [0, 1]
    (:func:`planit.reliability.agreement_with_others` over ``rooms``' labels).

    For every trajectory an annotator labelled alongside others: 1 - |their
    score - the others' aggregate| / 4 (scores run 1 to 5), averaged. Annotators
    who never labelled alongside anyone are absent (weighted
    :data:`planit.reliability.DEFAULT_WEIGHT`). A simulated crowd has no gold, so
    these are its :func:`planit.reliability.learning_weights`, as in the service.
    """
    return agreement_with_others(
        (
            [(a, annotator_score(segs)) for a, segs in t.labels]
            for r in rooms
            for t in r.trajectories
        ),
        how,
    )


def fit_rooms(
    rooms: Sequence[Room], settings: Settings, *, annotators: int | None = None, seed: int = 0
) -> AffordanceParams:
    """EM on the bad segments of ``rooms`` (only the first ``annotators`` labels of each)."""
    reliability = (
        learning_weights({}, annotator_reliability(rooms, settings.aggregate))
        if settings.reliability_weights
        else {}
    )
    data, areas, weights, exposed = [], [], [], []
    for room in rooms:
        parts, part_weights = [], []
        seen, seen_weight = [], []
        for t in room.trajectories:
            labels = t.labels[:annotators]
            if labels:
                # Every label saw every waypoint: the exposure, weighted as its waypoints are.
                seen.append(np.asarray(t.waypoints, dtype=float)[:, :2])
                saw = (
                    sum(reliability.get(a, DEFAULT_WEIGHT) for a, _ in labels)
                    if settings.reliability_weights
                    else len(labels)
                )
                seen_weight.append(np.full(len(t.waypoints), float(saw)))
            for annotator, segments in labels:
                for s in segments:
                    if s.label == "bad":
                        points = segment_waypoints(t.waypoints, s.start_s, s.end_s, settings.k)
                        parts.append(points)
                        part_weights.append(
                            np.full(len(points), reliability.get(annotator, DEFAULT_WEIGHT))
                        )
        if parts:
            instances = instances_of(room.spec, presence=settings.presence)
            data.append((np.concatenate(parts), instances))
            areas.append(geometry.polygon_area(room.spec.room.polygon))
            weights.append(np.concatenate(part_weights))
            exposed.append(
                exposure.ExposureRoom(
                    data[-1][0][:, :2],
                    np.concatenate(seen),
                    np.concatenate(seen_weight),
                    instances,
                    weights[-1] if settings.reliability_weights else None,
                )
            )
    training = training_set(
        data,
        areas=areas if settings.background else None,
        weights=weights if settings.reliability_weights else None,
    )
    config = replace(
        settings.em,
        background=settings.background,
        corridor=settings.corridor,
        planar_distance=settings.planar_distance,
    )
    params = fit(training, np.random.default_rng(seed), config).params
    if not settings.exposure:
        return params
    return exposure.fit(exposure.exposure_set(exposed), params, config).params


@dataclass
class Scorers:
    """Everything trained on the training rooms that the costs need."""

    params: AffordanceParams
    tpp: baselines.TPPModel | None
    rng: np.random.Generator
    gbm: GBMModel | None = None

    def _tpp(self) -> baselines.TPPModel:
        if self.tpp is None:
            raise ValueError("TPP was not trained: pass with_tpp=True to train()")
        return self.tpp

    def _gbm(self) -> GBMModel:
        if self.gbm is None:
            raise ValueError("GBM was not trained: pass with_gbm=True to train()")
        return self.gbm

    def costs(self, method: str, room: Room) -> list[float]:
        """The cost by ``method`` (any of BASELINES, BEYOND_PAPER, LEARNED) of each trajectory."""
        if method == "gbm":  # one prediction call for the whole room
            return self._gbm().trajectory_costs([t.waypoints for t in room.trajectories], room.spec)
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


def train_gbm_on(rooms: Sequence[Room], settings: Settings, seed: int) -> GBMModel:
    """GBM on every labelled segment of ``rooms`` (k waypoints each, as EM)."""
    labelled = [
        (room.spec, [(t.waypoints, segs) for t in room.trajectories for _, segs in t.labels])
        for room in rooms
    ]
    return train_gbm(labelled, k=settings.k, seed=seed)


def train(
    rooms: Sequence[Room],
    settings: Settings,
    *,
    seed: int = 0,
    with_tpp: bool = True,
    with_gbm: bool = False,
) -> Scorers:
    """The learned model and (when asked for) TPP and GBM, trained on ``rooms``."""
    rng = np.random.default_rng(seed)
    return Scorers(
        fit_rooms(rooms, settings, seed=seed),
        train_tpp_on(rooms, settings, rng) if with_tpp else None,
        rng,
        train_gbm_on(rooms, settings, seed) if with_gbm else None,
    )


def _train_for(
    rooms: Sequence[Room], settings: Settings, methods: Sequence[str], seed: int
) -> Scorers:
    """:func:`train`, with TPP and GBM only when ``methods`` scores them."""
    return train(rooms, settings, seed=seed, with_tpp="tpp" in methods, with_gbm="gbm" in methods)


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


class TooFewRooms(ValueError):
    """A within-category protocol asked for more folds than the category has rooms."""


def folds_of(rooms: Sequence[Room], n: int, rng: np.random.Generator) -> list[list[Room]]:
    order = rng.permutation(len(rooms))
    return [[rooms[i] for i in order[f::n]] for f in range(min(n, len(rooms)))]


def category_folds(
    rooms: Sequence[Room], category: str, settings: Settings, seed: int
) -> list[list[Room]]:
    """The rooms of ``category`` in ``settings.folds`` seeded folds (TooFewRooms if short)."""
    mine = [r for r in rooms if r.category == category]
    if len(mine) < settings.folds:
        raise TooFewRooms(
            f"{category.replace('_', ' ')}: {len(mine)} room(s) with labelled trajectories, "
            f"fewer than the {settings.folds} folds; label more rooms or use fewer folds "
            "(at least 2)"
        )
    return folds_of(mine, settings.folds, np.random.default_rng(seed))


def label_count(rooms: Sequence[Room]) -> int:
    return sum(len(t.labels) for r in rooms for t in r.trajectories)


def subsample_labels(rooms: Sequence[Room], n: int, rng: np.random.Generator) -> list[Room]:
    """The rooms with ``n`` of their labels drawn uniformly (all if fewer); emptied ones dropped."""
    where = [
        (r, t, i)
        for r, room in enumerate(rooms)
        for t, traj in enumerate(room.trajectories)
        for i in range(len(traj.labels))
    ]
    if n >= len(where):
        return list(rooms)
    keep: dict[tuple[int, int], list[int]] = {}
    for j in np.sort(rng.choice(len(where), size=n, replace=False)):
        r, t, i = where[int(j)]
        keep.setdefault((r, t), []).append(i)
    out = []
    for r, room in enumerate(rooms):
        kept = [
            replace(traj, labels=[traj.labels[i] for i in keep[(r, t)]])
            for t, traj in enumerate(room.trajectories)
            if (r, t) in keep
        ]
        if kept:
            out.append(Room(room.spec, kept))
    return out


def within_category(
    rooms: Sequence[Room],
    category: str,
    settings: Settings,
    *,
    methods: Sequence[str] = BASELINES + BEYOND_PAPER + LEARNED,
    labels: int | None = None,
    sample_seed: int = 0,
    seed: int = 0,
    tick: Callable[[], None] | None = None,
) -> dict[str, dict[str, Summary]]:
    """Cross-validated metrics per method on the rooms of ``category``.

    ``seed`` picks the folds (and seeds training); with ``labels``, each fold
    trains on that many of its training rooms' labels, drawn with ``sample_seed``.
    """
    return _cross_validated(rooms, category, settings, (), methods, labels, sample_seed, seed, tick)


def with_other_categories(
    rooms: Sequence[Room],
    category: str,
    settings: Settings,
    *,
    methods: Sequence[str] = BASELINES + BEYOND_PAPER + LEARNED,
    seed: int = 0,
    tick: Callable[[], None] | None = None,
) -> dict[str, dict[str, Summary]]:
    """:func:`within_category`'s folds and test rooms, each fold trained on the other
    folds' rooms *and* on every room of the other categories.

    Beyond the paper, whose protocols train on one category: the service's learn fits
    one model to every label, whatever the room, so this is the model a user of the API
    gets, scored on rooms it has not seen. The test rooms and their order are
    :func:`within_category`'s with the same ``seed``, so the two pair room by room.
    """
    others = [r for r in rooms if r.category != category]
    return _cross_validated(rooms, category, settings, others, methods, None, 0, seed, tick)


def _cross_validated(
    rooms: Sequence[Room],
    category: str,
    settings: Settings,
    also_training: Sequence[Room],
    methods: Sequence[str],
    labels: int | None,
    sample_seed: int,
    seed: int,
    tick: Callable[[], None] | None,
) -> dict[str, dict[str, Summary]]:
    groups: Groups = {}
    folds = category_folds(rooms, category, settings, seed)
    for f, test in enumerate(folds):
        training = [r for g, fold in enumerate(folds) if g != f for r in fold]
        training += also_training
        if labels is not None:
            training = subsample_labels(training, labels, np.random.default_rng([sample_seed, f]))
        _score(_train_for(training, settings, methods, seed + f), test, methods, settings, groups)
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
    _score(_train_for(training, settings, methods, seed), test, methods, settings, groups)
    return {m: evaluate(g) for m, g in groups.items()}


#: The learning curve's training sizes, in labels per fold (then all of them).
LABEL_COUNTS: tuple[int, ...] = (50, 100, 200, 400, 800, 1600)
#: The methods on the learning curve.
CURVE_METHODS: tuple[str, ...] = ("planit-max", "gbm")
#: A curve point: (labels used per fold, mean misclassification over seeds, sd over seeds).
CurvePoint = tuple[int, float, float]


def curve_sizes(rooms: Sequence[Room], category: str, settings: Settings) -> list[int | None]:
    """The sizes of LABEL_COUNTS below every fold's training labels, then None (all labels)."""
    folds = category_folds(rooms, category, settings, settings.seed)
    available = min(
        label_count([r for g, fold in enumerate(folds) if g != f for r in fold])
        for f in range(len(folds))
    )
    return [n for n in LABEL_COUNTS if n < available] + [None]


def learning_curve(
    rooms: Sequence[Room],
    category: str,
    settings: Settings,
    *,
    methods: Sequence[str] = CURVE_METHODS,
    seeds: Sequence[int] = (0, 1),
    full: Mapping[str, Mapping[str, Summary]] | None = None,
    tick: Callable[[], None] | None = None,
) -> dict[str, list[CurvePoint]]:
    """Misclassification against the labels each fold trains on, per method.

    The folds are those of :func:`within_category` with ``settings.seed``; each
    seed draws its own labels. The last point uses every label (the same for
    every seed, so run once, or taken from ``full``, a within-category result
    with ``settings.seed`` that already scores ``methods``); its x is the mean
    over folds of the training labels.
    """
    mine = [r for r in rooms if r.category == category]
    folds = category_folds(mine, category, settings, settings.seed)
    every = int(np.mean([label_count(mine) - label_count(fold) for fold in folds]))
    curves: dict[str, list[CurvePoint]] = {m: [] for m in methods}
    for n in curve_sizes(rooms, category, settings):
        if n is None and full is not None:
            runs: list[Mapping[str, Mapping[str, Summary]]] = [full]
        else:
            runs = [
                within_category(
                    rooms, category, settings, methods=methods, labels=n,
                    sample_seed=s, seed=settings.seed,
                )
                for s in (seeds if n is not None else seeds[:1])
            ]  # fmt: skip
        for m in methods:
            rates = [r[m]["misclassification"].mean for r in runs]
            defined = [r for r in rates if np.isfinite(r)]  # a seed whose rooms all tie is n/a
            mean = float(np.mean(defined)) if defined else float("nan")
            sd = float(np.std(defined)) if defined else float("nan")
            curves[m].append((every if n is None else n, mean, sd))
        if tick:
            tick()
    return curves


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
