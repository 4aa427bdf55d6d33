"""``planit evaluate``: the paper's protocols on the labels in the database, and the report.

Reads every room, trajectory and label (submissions not excluded), runs the
protocols of :mod:`planit.evaluation.protocol` (on those labels and, when
asked, on the same rooms relabelled by simulated crowds), fits one model on
every room for its heatmaps, and writes ``report.md`` with its figures into a
directory.
"""

from __future__ import annotations

import datetime as dt
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from app.models import Environment, LabelSubmission, Trajectory
from app.services import campaign_report, world
from app.settings import Settings as AppSettings
from planit.affordance import heatmaps
from planit.affordance.em import EMConfig
from planit.affordance.params import AT_A_DISTANCE, TYPES
from planit.affordance.priors import Prior
from planit.evaluation import options, report
from planit.evaluation.protocol import (
    CATEGORIES,
    CurvePoint,
    Labelled,
    Room,
    Settings,
    category_folds,
    cross_category,
    curve_sizes,
    fit_rooms,
    group_rooms,
    label_count,
    learning_curve,
    within_category,
)
from planit.evaluation.scores import Aggregate
from planit.evaluation.true_cost import true_cost_rates
from planit.preferences import get_preference
from planit.segments import Segment
from planit.world.spec import EnvironmentSpec


def protocol_settings(
    settings: AppSettings, *, folds: int, seed: int, aggregate: Aggregate
) -> Settings:
    """The protocols' settings, learning with the service's ``PLANIT_LEARN_WAYPOINTS_PER_SEGMENT``,
    ``PLANIT_LEARN_PRIOR_STRENGTH``, ``PLANIT_LEARN_BACKGROUND``, ``PLANIT_LEARN_PRESENCE``,
    ``PLANIT_LEARN_CORRIDOR``, ``PLANIT_LEARN_PLANAR_DISTANCE`` and ``PLANIT_LEARN_EXPOSURE``.

    EM always makes 2 starts (the protocols' choice, :class:`planit.evaluation.protocol.Settings`)
    of at most EMConfig's default 200 iterations, without reliability weights:
    ``PLANIT_LEARN_RESTARTS``, ``PLANIT_LEARN_MAX_ITER`` and
    ``PLANIT_LEARN_RELIABILITY_WEIGHTS`` are not read (the report compares reliability
    weights as an option of its own, :mod:`planit.evaluation.options`).
    """
    return Settings(
        folds=folds,
        seed=seed,
        aggregate=aggregate,
        k=settings.learn_waypoints_per_segment,
        em=EMConfig(n_restarts=2, prior=Prior(settings.learn_prior_strength)),
        background=settings.learn_background,
        presence=settings.learn_presence,
        corridor=settings.learn_corridor,
        planar_distance=settings.learn_planar_distance,
        exposure=settings.learn_exposure,
    )


def load_rooms(session: Session) -> list[Room]:
    """Every navigation room with its labelled trajectories, from the database."""
    specs = [
        EnvironmentSpec.model_validate(e.spec)
        for e in session.scalars(select(Environment).where(world.is_navigation()))
    ]
    labels: dict[str, list[tuple[str, list[Segment]]]] = {}
    submissions = session.scalars(
        select(LabelSubmission)
        .where(LabelSubmission.excluded.is_(False), world.labels_on_navigation())
        .options(selectinload(LabelSubmission.segments))
        .order_by(LabelSubmission.id)
    )
    for sub in submissions:
        segments = [Segment(s.start_s, s.end_s, s.label.value) for s in sub.segments]
        labels.setdefault(sub.trajectory_id, []).append((str(sub.annotator_id), segments))
    trajectories = [
        Labelled(t.id, t.environment_id, np.asarray(t.waypoints, dtype=float), labels[t.id])
        for t in session.scalars(select(Trajectory).where(Trajectory.id.in_(list(labels))))
    ]
    return group_rooms(specs, trajectories)


#: The ``--crowd`` name of the labels as loaded (the database's, or an exported dataset's).
LABELS = "labels"
#: The share of spammers in a simulated crowd named by ``--crowd``.
CROWD_SPAMMERS = 0.1
#: Label draws per learning-curve size: 2 keeps the 122-room report near 10 minutes here.
CURVE_SEEDS: tuple[int, ...] = (0, 1)


@dataclass(frozen=True)
class TableOne:
    """One crowd's Table I: misclassification and nDCG per category, method and metric."""

    within: report.ByCategory
    cross: report.ByCategory


def categories_of(rooms: Sequence[Room], settings: Settings) -> list[str]:
    """The categories ``rooms`` have, each checked to have a room per fold (TooFewRooms)."""
    categories = [c for c in CATEGORIES if any(r.category == c for r in rooms)]
    for c in categories:
        category_folds(rooms, c, settings, settings.seed)
    return categories


def crowds_of(rooms: list[Room], names: Sequence[str], seed: int) -> dict[str, list[Room]]:
    """Crowd name -> the rooms labelled by it: ``LABELS`` the rooms as they are, any other
    name a simulated crowd with that preference (:func:`options.relabel`, ValueError if
    unknown) and ``CROWD_SPAMMERS`` spammers."""
    return {
        name: rooms
        if name == LABELS
        else options.relabel(rooms, spammers=CROWD_SPAMMERS, preference=name, seed=seed)
        for name in dict.fromkeys(names)
    }


#: The options are compared on a crowd of the model's own family and on one outside it
#: (docs/simulated-crowds.md): an option that only helps the first is tuned to the simulator.
OPTION_CROWDS: tuple[str, ...] = ("planit", "proxemic")


def progress_steps(
    rooms: Sequence[Room], settings: Settings, *, crowds: int = 1, compare_options: bool = True
) -> int:
    """How many times :func:`write_report` calls ``progress``."""
    categories = categories_of(rooms, settings)
    per_crowd = settings.folds * len(categories) + len(categories) * (len(categories) - 1)
    curve = sum(len(curve_sizes(rooms, c, settings)) for c in categories)
    compared = (
        len(OPTION_CROWDS) * len(options.SPAMMER_SHARES) * len(options.VARIANTS) * len(categories)
    )
    return crowds * per_crowd + curve + (compared if compare_options else 0) + 1


def table_one(
    rooms: Sequence[Room],
    categories: Sequence[str],
    settings: Settings,
    progress: Callable[[str], None],
) -> TableOne:
    """Every method within category, and PlanIt across categories, on ``rooms``."""
    within = {
        c: within_category(rooms, c, settings, seed=settings.seed, tick=lambda: progress("fold"))
        for c in categories
    }
    cross = {}
    for train_c in categories:
        for test_c in categories:
            if train_c != test_c:
                cross[test_c] = cross_category(rooms, train_c, test_c, settings, seed=settings.seed)
                progress(f"{train_c} -> {test_c}")
    return TableOne(within, cross)


def _crowd_title(name: str) -> str:
    if name == LABELS:
        return "the labels"
    return f"a simulated crowd with the {name!r} preference ({CROWD_SPAMMERS:.0%} spammers)"


def _table_one_lines(
    name: str, table: TableOne, categories: Sequence[str], settings: Settings
) -> list[str]:
    return [
        f"## Misclassification rate (standard error over rooms): {_crowd_title(name)}",
        "",
        "Lower is better; chance is 0.5. Within category: "
        f"{settings.folds}-fold cross-validation over rooms. Cross category: trained on "
        "the other category's rooms. GBM is beyond the paper (docs/evaluation.md).",
        "",
        report.table_one(report.table_rows(table.within, table.cross, categories), categories),
        "",
        "Margins (misclassification of the other method minus PlanIt's best aggregation, "
        "positive when PlanIt is better), paired over the same test rooms:",
        "",
        *report.margin_lines(table.within, categories),
        "",
    ]


def _ndcg_figures(
    tables: dict[str, TableOne], categories: Sequence[str], directory: Path
) -> list[str]:
    figures = []
    for name, table in tables.items():
        prefix = "ndcg" if name == LABELS else f"ndcg-{name}"
        for c in categories:
            title = f"nDCG, {report.plural(c)} (within category), {_crowd_title(name)}"
            chart = report.bar_chart(title, table.within[c])
            figures.append(report.save(chart, directory, f"{prefix}-{c}.png"))
    return figures


def _model_figures(rooms: Sequence[Room], settings: Settings, directory: Path) -> list[str]:
    """Heatmaps (and edge curves) of a model fit on every room."""
    model = fit_rooms(rooms, settings, seed=settings.seed)
    pictures = []
    for i in model.components:
        kind = TYPES[i]
        image = heatmaps.activity_heatmap(model, i)
        pictures.append(report.save(image, directory, f"heatmap-{kind.value}.png"))
        if AT_A_DISTANCE[i]:
            edge = heatmaps.edge_curve(model, i)
            pictures.append(report.save(edge, directory, f"edge-{kind.value}.png"))
    return pictures


def _curve_lines(
    curves: dict[str, dict[str, list[CurvePoint]]], directory: Path, seeds: Sequence[int]
) -> list[str]:
    lines = {
        f"{c.replace('_', ' ')}, {report.display(m)}": curve
        for c, by_method in curves.items()
        for m, curve in by_method.items()
    }
    chart = report.curve_chart("Learning curve: within category, held-out rooms", lines)
    png = report.save(chart, directory, "learning-curve.png")
    return [
        "## Learning curve",
        "",
        "Misclassification on the held-out rooms of the same folds, each fold trained on n "
        f"labels drawn at random from its training rooms (mean and sd over {len(seeds)} "
        "draws), then on all of them.",
        "",
        f"![{png}]({png})",
        "",
        *report.curve_table(curves),
    ]


def _header(rooms: Sequence[Room], categories: Sequence[str], took_s: float) -> list[str]:
    counts = ", ".join(
        f"{sum(r.category == c for r in rooms)} {report.plural(c)}" for c in categories
    )
    n_traj = sum(len(r.trajectories) for r in rooms)
    return [
        "# PlanIt evaluation",
        "",
        f"{len(rooms)} rooms ({counts}), {n_traj} labelled trajectories, "
        f"{label_count(rooms)} labels. "
        f"Written {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC in {took_s:.0f} s.",
        "",
    ]


def _settings_lines(settings: Settings, crowds: list[str], curve_seeds: Sequence[int]) -> list[str]:
    return [
        "## Settings",
        "",
        "```",
        *[f"{k}: {v}" for k, v in asdict(settings).items()],
        f"crowds: {crowds}",
        f"learning-curve seeds: {list(curve_seeds)}",
        "```",
        "",
    ]


def _manipulation_lines(directory: Path) -> list[str]:
    """A link to the manipulation table, when ``planit evaluate --manipulation`` wrote it."""
    if not (directory / "manipulation.md").exists():
        return []
    return [
        "## Manipulation",
        "",
        "Carrying a knife, a glass of water or a hot mug near people: the learned "
        "attribute-pair cost against distance-only and hand-written-rule baselines on "
        "held-out simulated scenes, in [manipulation.md](manipulation.md).",
        "",
    ]


def write_report(
    rooms: list[Room],
    directory: Path,
    settings: Settings,
    *,
    crowds: dict[str, list[Room]] | None = None,
    curve_seeds: Sequence[int] = CURVE_SEEDS,
    compare_options: bool = True,
    progress: Callable[[str], None] = lambda _step: None,
) -> Path:
    """Run every protocol on ``rooms`` and write ``directory/report.md``; returns its path.

    ``crowds`` (default ``{LABELS: rooms}``, see :func:`crowds_of`) are the label
    sets Table I, its margins and nDCG are reported for; the learning curve, the
    options comparison and the heatmaps use ``rooms``. The true-cost section scores each
    of ``OPTION_CROWDS`` on its crowd in ``crowds``, or on ``rooms`` relabelled by it
    (seconds: no fit).
    """
    began = time.perf_counter()
    directory.mkdir(parents=True, exist_ok=True)
    categories = categories_of(rooms, settings)
    crowds = crowds or {LABELS: rooms}
    tables = {name: table_one(r, categories, settings, progress) for name, r in crowds.items()}
    full = tables[LABELS].within if LABELS in tables and crowds[LABELS] is rooms else {}
    curves = {
        c: learning_curve(
            rooms, c, settings, seeds=curve_seeds, full=full.get(c),
            tick=lambda: progress("learning curve"),
        )
        for c in categories
    }  # fmt: skip
    option_lines: list[str] = []
    if compare_options:
        for crowd in OPTION_CROWDS:
            compared = options.compare(
                rooms, categories, settings, preference=crowd, tick=lambda: progress("option")
            )
            option_lines += report.options_table(compared, categories, crowd=crowd)
    truths = {
        name: true_cost_rates(
            crowds.get(name)
            or options.relabel(rooms, spammers=CROWD_SPAMMERS, preference=name, seed=settings.seed),
            get_preference(name),
            categories,
            settings,
        )
        for name in OPTION_CROWDS
    }
    pictures = _model_figures(rooms, settings, directory)
    progress("heatmaps")
    figures = _ndcg_figures(tables, categories, directory)
    lines = [
        *_header(rooms, categories, time.perf_counter() - began),
        *[line for n, t in tables.items() for line in _table_one_lines(n, t, categories, settings)],
        "## nDCG",
        "",
        *[f"![{f}]({f})" for f in figures],
        "",
        *_curve_lines(curves, directory, curve_seeds),
        *report.true_cost_lines(truths, {n: t.within for n, t in tables.items()}, categories),
        *campaign_report.report_lines(directory),
        *option_lines,
        *_manipulation_lines(directory),
        "## The evaluated model (fit on every room)",
        "",
        *[f"![{p}]({p})" for p in pictures],
        "",
        *_settings_lines(settings, list(crowds), curve_seeds),
    ]
    path = directory / "report.md"
    path.write_text("\n".join(lines))
    return path
