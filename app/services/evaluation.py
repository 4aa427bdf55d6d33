"""``planit evaluate``: the paper's protocols on the labels in the database, and the report.

Reads every room, trajectory and label (submissions not excluded), runs the
protocols of :mod:`planit.evaluation.protocol`, fits one model on every room
for its heatmaps, and writes ``report.md`` with its figures into a directory.
"""

from __future__ import annotations

import datetime as dt
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from app.models import Environment, LabelSubmission, Trajectory
from planit.affordance import heatmaps
from planit.affordance.params import AT_A_DISTANCE, TYPES
from planit.evaluation import options, report
from planit.evaluation.metrics import Summary
from planit.evaluation.protocol import (
    BASELINES,
    CATEGORIES,
    LEARNED,
    Labelled,
    Room,
    Settings,
    cross_category,
    fit_rooms,
    group_rooms,
    learning_curve,
    within_category,
)
from planit.segments import Segment
from planit.world.spec import EnvironmentSpec


def load_rooms(session: Session) -> list[Room]:
    """Every room with its labelled trajectories, from the database."""
    specs = [EnvironmentSpec.model_validate(e.spec) for e in session.scalars(select(Environment))]
    labels: dict[str, list[tuple[str, list[Segment]]]] = {}
    submissions = session.scalars(
        select(LabelSubmission)
        .where(LabelSubmission.excluded.is_(False))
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


def write_report(
    rooms: list[Room],
    directory: Path,
    settings: Settings,
    *,
    curve_seeds: tuple[int, ...] = (0, 1),
    compare_options: bool = True,
    progress: Callable[[str], None] = lambda _step: None,
) -> Path:
    """Run every protocol on ``rooms`` and write ``directory/report.md``; returns its path."""
    began = time.perf_counter()
    directory.mkdir(parents=True, exist_ok=True)
    categories = [c for c in CATEGORIES if any(r.category == c for r in rooms)]
    within: ByCategory = {}
    for c in categories:
        within[c] = within_category(
            rooms, c, settings, seed=settings.seed, tick=lambda: progress("fold")
        )
    cross: ByCategory = {}
    for train_c in categories:
        for test_c in categories:
            if train_c != test_c:
                cross[test_c] = cross_category(rooms, train_c, test_c, settings, seed=settings.seed)
                progress(f"{train_c} -> {test_c}")
    curves = {
        c: learning_curve(
            rooms, c, settings, seeds=curve_seeds, tick=lambda: progress("learning curve")
        )
        for c in categories
    }
    option_lines: list[str] = []
    if compare_options:
        compared = options.compare(rooms, categories, settings, tick=lambda: progress("option"))
        option_lines = _options_table(compared, categories)
    model = fit_rooms(rooms, settings, seed=settings.seed)
    progress("heatmaps")
    figures = [
        report.save(
            report.bar_chart(f"nDCG, {c.replace('_', ' ')}s (within category)", within[c]),
            directory,
            f"ndcg-{c}.png",
        )
        for c in categories
    ]
    curve_png = report.save(
        report.curve_chart("Learning curve: planit (max), within category", curves),
        directory,
        "learning-curve.png",
    )
    pictures = []
    for i, kind in enumerate(TYPES):
        image = heatmaps.activity_heatmap(model, i)
        pictures.append(report.save(image, directory, f"heatmap-{kind.value}.png"))
        if AT_A_DISTANCE[i]:
            edge = heatmaps.edge_curve(model, i)
            pictures.append(report.save(edge, directory, f"edge-{kind.value}.png"))
    counts = ", ".join(
        f"{sum(r.category == c for r in rooms)} {c.replace('_', ' ')}s" for c in categories
    )
    n_traj = sum(len(r.trajectories) for r in rooms)
    n_labels = sum(len(t.labels) for r in rooms for t in r.trajectories)
    took = time.perf_counter() - began
    lines = [
        "# PlanIt evaluation",
        "",
        f"{len(rooms)} rooms ({counts}), {n_traj} labelled trajectories, {n_labels} labels. "
        f"Written {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC in {took:.0f} s.",
        "",
        "## Misclassification rate (standard error over rooms)",
        "",
        "Lower is better; chance is 0.5. Within category: "
        f"{settings.folds}-fold cross-validation over rooms. Cross category: trained on "
        "the other category's rooms.",
        "",
        report.table_one(_table_rows(within, cross, categories), categories),
        "",
        *_margins(within, categories),
        "",
        "## nDCG",
        "",
        *[f"![{f}]({f})" for f in figures],
        "",
        "## Learning curve",
        "",
        f"![{curve_png}]({curve_png})",
        "",
        *_curve_table(curves),
        "",
        *option_lines,
        "## The evaluated model (fit on every room)",
        "",
        *[f"![{p}]({p})" for p in pictures],
        "",
        "## Settings",
        "",
        "```",
        *[f"{k}: {v}" for k, v in asdict(settings).items()],
        f"learning-curve seeds: {list(curve_seeds)}",
        "```",
        "",
    ]
    path = directory / "report.md"
    path.write_text("\n".join(lines))
    return path


ByCategory = dict[str, dict[str, dict[str, Summary]]]  # category -> method -> metric


def _table_rows(
    within: ByCategory, cross: ByCategory, categories: list[str]
) -> list[tuple[str, dict[str, Summary | None]]]:
    def rate(results: ByCategory, category: str, method: str) -> Summary | None:
        return results.get(category, {}).get(method, {}).get("misclassification")

    rows = [(m, {c: rate(within, c, m) for c in categories}) for m in BASELINES]
    for kind, results in (("within", within), ("cross", cross)):
        rows += [
            (
                f"ours ({m.removeprefix('planit-')}), {kind} category",
                {c: rate(results, c, m) for c in categories},
            )
            for m in LEARNED
        ]
    return rows


def _margins(within: ByCategory, categories: list[str], ours: str = "planit-max") -> list[str]:
    """How far ours (max) is below the best baseline, per category, with a combined se."""
    lines = []
    for c in categories:
        rate = {m: within[c][m]["misclassification"] for m in (*BASELINES, ours)}
        best = min(BASELINES, key=lambda m: rate[m].mean)
        margin = rate[best].mean - rate[ours].mean
        se = float(np.hypot(rate[best].se, rate[ours].se))
        verdict = "below" if margin > 0 else "above"
        lines.append(
            f"- {c.replace('_', ' ')}s: ours (max) {rate[ours]} is {abs(margin):.3f} "
            f"(se {se:.3f}, unpaired) {verdict} the best baseline, {best} {rate[best]}."
        )
    return lines


def _options_table(
    compared: dict[float, dict[str, dict[str, Summary]]], categories: list[str]
) -> list[str]:
    """The beyond-the-paper options against the plain model, per spammer share."""
    head = "| spammers | variant | " + " | ".join(c.replace("_", " ") for c in categories) + " |"
    rows = [head, "|---|---|" + "---|" * len(categories)]
    mean_by_variant: dict[str, list[float]] = {}
    for share, variants in compared.items():
        for variant, by_category in variants.items():
            cells = " | ".join(report.cell(by_category.get(c)) for c in categories)
            rows.append(f"| {share:.0%} | {variant} | {cells} |")
            mean_by_variant.setdefault(variant, []).extend(
                by_category[c].mean for c in categories if c in by_category
            )
    best = min(mean_by_variant, key=lambda v: float(np.mean(mean_by_variant[v])))
    summary = ", ".join(f"{v} {np.mean(m):.3f}" for v, m in mean_by_variant.items())
    return [
        "## Beyond the paper: background component and reliability weights",
        "",
        "Misclassification rate (standard error) of ours (max), within category, on the "
        "same trajectories labelled again by simulated crowds with 0 %, 10 % and 30 % "
        "spammers (30 annotators, 3 labels per trajectory, 10 % label noise).",
        "",
        *rows,
        "",
        f"Mean over spammer shares and categories: {summary}; best: **{best}**.",
        "",
    ]


def _curve_table(curves: dict[str, list[tuple[int, float, float]]]) -> list[str]:
    sizes = sorted({m for curve in curves.values() for m, _, _ in curve})
    head = "| category | " + " | ".join(f"{m} annotator(s)" for m in sizes) + " |"
    rows = [
        f"| {c.replace('_', ' ')} | "
        + " | ".join(f"{v:.3f} (sd {sd:.3f})" if np.isfinite(v) else "n/a" for _, v, sd in curve)
        + " |"
        for c, curve in curves.items()
    ]
    return [head, "|---|" + "---|" * len(sizes), *rows]
