"""Campaigns under each assignment policy, compared: the learning curve by labels.

``planit evaluate --campaign`` runs :func:`run_study` over the evaluated rooms
(a campaign per crowd, arm and seed, :mod:`app.services.campaign`) and writes
``campaign.md`` with two charts per crowd; ``report.md`` shows the charts and
links it (:func:`report_lines`). The arms are ``balanced`` and ``active``
under each informativeness score, ``committee`` and ``coverage``
(docs/active.md). Everything is paired: for one
crowd and seed every arm meets the same annotators and is scored on the same
held-out rooms, so differences are taken room by room.
"""

from __future__ import annotations

import json
import multiprocessing
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from app.services.campaign import (
    CampaignPoint,
    CampaignResult,
    CampaignSpec,
    Scores,
    run_campaign,
)
from app.settings import Settings
from planit.evaluation.metrics import summarise
from planit.evaluation.protocol import Room
from planit.evaluation.report import curve_chart, save

#: The simulated crowds of the study: the model's own family, and one outside it.
CROWDS: tuple[str, ...] = ("planit", "proxemic")
SEEDS: tuple[int, ...] = (0, 1)
#: The study's arms: name -> (policy, informativeness method).
ARMS: dict[str, tuple[Literal["balanced", "active"], Literal["committee", "coverage"] | None]] = {
    "balanced": ("balanced", None),
    "active (committee)": ("active", "committee"),
    "active (coverage)": ("active", "coverage"),
}
BASELINE = "balanced"
#: The study's summary, read back by :func:`report_lines`.
SUMMARY = "campaign.json"

Truth = Literal["crowd", "truth"]
#: What each ground truth is called in the report.
TRUTHS: dict[Truth, str] = {
    "crowd": "against the held-out labels",
    "truth": "against the true preference",
}

#: crowd -> arm -> one result per seed, in seed order.
Study = dict[str, dict[str, list[CampaignResult]]]


def run_study(
    rooms: Sequence[Room],
    settings: Settings,
    *,
    crowds: Sequence[str] = CROWDS,
    seeds: Sequence[int] = SEEDS,
    arms: Sequence[str] = tuple(ARMS),
    labels: int | None = None,
    processes: int = 1,
    progress: Callable[[str], None] | None = None,
) -> Study:
    """A campaign per crowd, arm and seed over ``rooms`` (``labels`` each; None: all).

    With ``processes`` > 1 that many campaigns run at once, each in a process of its
    own (each has its own scratch database); the results do not depend on it.
    """
    say = progress or (lambda _m: None)
    jobs = [
        (crowd, arm, CampaignSpec(*ARMS[arm], labels=labels, preference=crowd, seed=seed))
        for crowd in crowds
        for arm in arms
        for seed in seeds
    ]
    results: list[CampaignResult] = []
    if processes <= 1:
        for crowd, arm, spec in jobs:
            say(f"campaign: {crowd} crowd, {arm}, seed {spec.seed}")
            results.append(run_campaign(rooms, settings, spec, progress=say))
    else:
        # spawn, not fork: the parent holds database connections and threads.
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=processes, mp_context=context) as pool:
            futures = [pool.submit(run_campaign, rooms, settings, spec) for _, _, spec in jobs]
            for (crowd, arm, spec), future in zip(jobs, futures, strict=True):
                results.append(future.result())
                say(
                    f"campaign done: {crowd} crowd, {arm}, seed {spec.seed} "
                    f"({results[-1].seconds:.0f} s)"
                )
    study: Study = {}
    for (crowd, arm, _spec), result in zip(jobs, results, strict=True):
        study.setdefault(crowd, {}).setdefault(arm, []).append(result)
    return study


@dataclass(frozen=True)
class Row:
    """One checkpoint of one crowd and arm: the arm's and the baseline's mean over seeds,
    and their paired difference (arm - baseline) over (seed, held-out room)."""

    labels: int
    baseline: float
    arm: float
    difference: float
    difference_se: float


def _scores(point: CampaignPoint, against: Truth) -> Scores:
    return point.crowd if against == "crowd" else point.truth


def aligned(runs: Sequence[CampaignResult]) -> list[list[CampaignPoint]]:
    """The runs' points checkpoint by checkpoint: those at a label count every run scored
    (a run with no model yet has no point there), then every run's last point ("all")."""
    if not runs or any(not r.points for r in runs):
        return []
    shared = set.intersection(*({p.labels for p in r.points[:-1]} for r in runs))
    out = [[next(p for p in r.points if p.labels == n) for r in runs] for n in sorted(shared)]
    return [*out, [r.points[-1] for r in runs]]


def rows_of(
    baseline: Sequence[CampaignResult], arm: Sequence[CampaignResult], against: Truth = "crowd"
) -> list[Row]:
    """The checkpoints every run of both reached, in order (the last is "all");
    ``against`` names the ground truth (:class:`app.services.campaign.CampaignPoint`)."""
    rows = []
    for points in aligned([*baseline, *arm]):
        b_points = [_scores(p, against) for p in points[: len(baseline)]]
        a_points = [_scores(p, against) for p in points[len(baseline) :]]
        diffs: list[float | None] = [
            None if a is None or b is None else a - b
            for bp, ap in zip(b_points, a_points, strict=True)
            for b, a in zip(bp.per_room, ap.per_room, strict=True)
        ]
        paired = summarise(diffs)
        rows.append(
            Row(
                labels=round(np.mean([p.labels for p in points[: len(baseline)]])),
                baseline=float(np.mean([p.misclassification for p in b_points])),
                arm=float(np.mean([p.misclassification for p in a_points])),
                difference=paired.mean,
                difference_se=paired.se,
            )
        )
    return rows


def labels_to_match(rows: Sequence[Row]) -> int | None:
    """The fewest labels at which the arm is at or below the baseline's misclassification
    with all labels (the last row); None if it never is."""
    if not rows:
        return None
    target = rows[-1].baseline
    return next((r.labels for r in rows if r.arm <= target), None)


def verdict(rows: Sequence[Row], arm: str = "active") -> str:
    """One sentence: how many labels ``arm`` needs to match balanced with all of them."""
    if not rows:
        return "no checkpoint was reached"
    every = rows[-1].labels
    needed = labels_to_match(rows)
    target = rows[-1].baseline
    if needed is None:
        return (
            f"{arm} never reaches {BASELINE}'s misclassification with all {every} labels "
            f"({target:.3f}); with all of them it is at {rows[-1].arm:.3f}" + _baseline_reach(rows)
        )
    share = needed / every
    return (
        f"{arm} reaches {BASELINE}'s misclassification with all {every} labels "
        f"({target:.3f}) at {needed} labels ({share:.0%} of them)"
        + ("" if share <= 0.5 else ": not within half")
        + _baseline_reach(rows)
    )


def _baseline_reach(rows: Sequence[Row]) -> str:
    """Where the baseline itself first reaches its last value: a flat curve makes "half
    the labels" say little about the arm."""
    every, target = rows[-1].labels, rows[-1].baseline
    own = next(r.labels for r in rows if r.baseline <= target)
    if own == every:
        return ""
    return f"; {BASELINE} itself is there from {own} labels ({own / every:.0%})"


def _sd(values: Sequence[float]) -> float:
    return float(np.std(values)) if len(values) > 1 else 0.0


def chart_curves(
    by_arm: Mapping[str, Sequence[CampaignResult]], against: Truth
) -> dict[str, list[tuple[int, float, float]]]:
    """Per arm: (labels, mean misclassification over seeds, sd over seeds) per checkpoint."""
    arms = list(by_arm)
    every = [r for runs in by_arm.values() for r in runs]
    curves: dict[str, list[tuple[int, float, float]]] = {arm: [] for arm in arms}
    for points in aligned(every):
        at = 0
        for arm in arms:
            mine = points[at : at + len(by_arm[arm])]
            at += len(mine)
            rates = [_scores(p, against).misclassification for p in mine]
            curves[arm].append(
                (round(np.mean([p.labels for p in mine])), float(np.mean(rates)), _sd(rates))
            )
    return curves


def _table(by_arm: Mapping[str, Sequence[CampaignResult]], against: Truth) -> list[str]:
    others = [a for a in by_arm if a != BASELINE]
    rows = {a: rows_of(by_arm[BASELINE], by_arm[a], against) for a in others}
    header = (
        f"| labels | {BASELINE} | "
        + " | ".join(f"{a} | {a} - {BASELINE} (paired se)" for a in others)
        + " |"
    )
    lines = [header, "|---:|---:|" + "---:|---:|" * len(others)]
    for i, first in enumerate(rows[others[0]]):
        cells = [f"{first.labels}", f"{first.baseline:.3f}"]
        for a in others:
            r = rows[a][i]
            cells += [f"{r.arm:.3f}", f"{r.difference:+.3f} ({r.difference_se:.3f})"]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def write_campaign_report(study: Study, directory: Path, *, seconds: float | None = None) -> Path:
    """``campaign.md``, two charts per crowd and the summary ``campaign.json`` in
    ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Active task choice: learning curves of whole campaigns",
        "",
        "Each campaign plays simulated annotators through the real hand-out, labels "
        "service and learn job (`planit crowd campaign`, [docs/active.md](../active.md)) "
        "and scores the current model (PlanIt, `max`) on held-out rooms it never hands "
        "out, against their crowd labels (as Table I) and against the crowd's true "
        "preference. Misclassification is averaged over those rooms, then over seeds; "
        f"each arm's difference from `{BASELINE}` is paired over (seed, room), with its "
        "standard error.",
        "",
    ]
    summary: dict[str, object] = {}
    for crowd, by_arm in study.items():
        first = by_arm[BASELINE][0]
        charts = {
            against: save(
                curve_chart(
                    f"{crowd} crowd: misclassification {title}", chart_curves(by_arm, against)
                ),
                directory,
                f"campaign-{crowd}{'' if against == 'crowd' else '-truth'}.png",
            )
            for against, title in TRUTHS.items()
        }
        lines += [
            f"## The `{crowd}` crowd",
            "",
            f"{first.train_rooms} rooms labelled ({first.trajectories} trajectories, "
            f"{first.stored} labels in all), {first.test_rooms} held out; "
            f"{first.spec.annotators} annotators ({first.spec.spammers:.0%} spammers), "
            f"{len(by_arm[BASELINE])} seeds.",
            "",
        ]
        entry: dict[str, object] = {"charts": charts}
        for against, title in TRUTHS.items():
            verdicts = {
                arm: verdict(rows_of(by_arm[BASELINE], by_arm[arm], against), arm)
                for arm in by_arm
                if arm != BASELINE
            }
            lines += [
                f"### Misclassification {title}",
                "",
                f"![{crowd} crowd, {title}]({charts[against]})",
                "",
                *_table(by_arm, against),
                "",
                *(f"- {v}." for v in verdicts.values()),
                "",
            ]
            entry[against] = {
                "verdicts": verdicts,
                "rows": {
                    arm: [asdict(r) for r in rows_of(by_arm[BASELINE], by_arm[arm], against)]
                    for arm in by_arm
                    if arm != BASELINE
                },
            }
        lines += [
            "Learn jobs per campaign: "
            + ", ".join(
                f"{arm} {np.mean([r.learns for r in runs]):.0f} "
                f"({np.mean([r.learn_seconds for r in runs]):.0f} s)"
                for arm, runs in by_arm.items()
            )
            + ".",
            "",
        ]
        summary[crowd] = entry
    if seconds is not None:
        lines += [f"The study took {seconds / 60:.1f} minutes.", ""]
    (directory / SUMMARY).write_text(json.dumps(summary, indent=2) + "\n")
    path = directory / "campaign.md"
    path.write_text("\n".join(lines))
    return path


def report_lines(directory: Path) -> list[str]:
    """The campaign charts and verdicts for ``report.md``, when ``campaign.json`` is there."""
    path = directory / SUMMARY
    if not path.exists():
        return []
    summary = json.loads(path.read_text())
    lines = [
        "## Learning curve by labels, per assignment policy",
        "",
        "Whole simulated campaigns through the real hand-out and learn job: `balanced` "
        "against `active` with each informativeness score ([campaign.md](campaign.md) has "
        "the tables and paired differences).",
        "",
    ]
    for crowd, entry in summary.items():
        for against, title in TRUTHS.items():
            lines += [f"![{crowd} crowd, {title}]({entry['charts'][against]})", ""]
            lines += [
                f"- `{crowd}` crowd, {title}: {v}." for v in entry[against]["verdicts"].values()
            ]
            lines.append("")
    return lines
