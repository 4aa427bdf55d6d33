"""Campaigns under each assignment policy, compared: the learning curve by labels.

``planit evaluate --campaign`` runs :func:`run_study` over the evaluated rooms
(a campaign per crowd, policy and seed, :mod:`app.services.campaign`) and
writes ``campaign.md`` with a chart per crowd; ``report.md`` shows the charts
and links it (:func:`report_lines`). Everything is paired: for one crowd and
seed both policies meet the same annotators and are scored on the same
held-out rooms, so their difference is taken room by room.
"""

from __future__ import annotations

import json
import multiprocessing
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from app.services.campaign import (
    POLICIES,
    CampaignPoint,
    CampaignResult,
    CampaignSpec,
    Policy,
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
#: The study's summary, read back by :func:`report_lines`.
SUMMARY = "campaign.json"

Study = dict[str, dict[Policy, list[CampaignResult]]]


def run_study(
    rooms: Sequence[Room],
    settings: Settings,
    *,
    crowds: Sequence[str] = CROWDS,
    seeds: Sequence[int] = SEEDS,
    labels: int | None = None,
    processes: int = 1,
    progress: Callable[[str], None] | None = None,
) -> Study:
    """A campaign per crowd, policy and seed over ``rooms`` (``labels`` each; None: all).

    With ``processes`` > 1 that many campaigns run at once, each in a process of its
    own (each has its own scratch database); the results do not depend on it.
    """
    say = progress or (lambda _m: None)
    specs = [
        CampaignSpec(policy=policy, labels=labels, preference=crowd, seed=seed)
        for crowd in crowds
        for policy in POLICIES
        for seed in seeds
    ]
    results: list[CampaignResult] = []
    if processes <= 1:
        for spec in specs:
            say(f"campaign: {spec.preference} crowd, {spec.policy}, seed {spec.seed}")
            results.append(run_campaign(rooms, settings, spec, progress=say))
    else:
        # spawn, not fork: the parent holds database connections and threads.
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=processes, mp_context=context) as pool:
            futures = [pool.submit(run_campaign, rooms, settings, spec) for spec in specs]
            for spec, future in zip(specs, futures, strict=True):
                results.append(future.result())
                say(
                    f"campaign done: {spec.preference} crowd, {spec.policy}, seed {spec.seed} "
                    f"({results[-1].seconds:.0f} s)"
                )
    study: Study = {}
    for spec, result in zip(specs, results, strict=True):
        study.setdefault(spec.preference, {}).setdefault(spec.policy, []).append(result)
    return study


@dataclass(frozen=True)
class Row:
    """One checkpoint of one crowd: each policy's mean over seeds, and active - balanced."""

    labels: int
    balanced: float
    active: float
    #: Paired difference active - balanced over (seed, held-out room); its standard error.
    difference: float
    difference_se: float


Truth = Literal["crowd", "truth"]
#: What each ground truth is called in the report.
TRUTHS: dict[Truth, str] = {
    "crowd": "against the held-out labels",
    "truth": "against the true preference",
}


def _scores(point: CampaignPoint, against: Truth) -> Scores:
    return point.crowd if against == "crowd" else point.truth


def rows_of(
    by_policy: Mapping[Policy, Sequence[CampaignResult]], against: Truth = "crowd"
) -> list[Row]:
    """The checkpoints both policies reached in every seed, in order; the last is "all".
    ``against`` names the ground truth (:class:`app.services.campaign.CampaignPoint`)."""
    balanced, active = by_policy["balanced"], by_policy["active"]
    n_points = min(len(r.points) for r in [*balanced, *active])
    rows = []
    for i in range(n_points):
        b_points = [r.points[i] for r in balanced]
        a_points = [r.points[i] for r in active]
        diffs: list[float | None] = [
            None if a is None or b is None else a - b
            for bp, ap in zip(b_points, a_points, strict=True)
            for b, a in zip(
                _scores(bp, against).per_room, _scores(ap, against).per_room, strict=True
            )
        ]
        paired = summarise(diffs)
        rows.append(
            Row(
                labels=round(np.mean([p.labels for p in b_points])),
                balanced=float(np.mean([_scores(p, against).misclassification for p in b_points])),
                active=float(np.mean([_scores(p, against).misclassification for p in a_points])),
                difference=paired.mean,
                difference_se=paired.se,
            )
        )
    return rows


def labels_to_match(rows: Sequence[Row]) -> int | None:
    """The fewest labels at which active is at or below balanced's misclassification with
    all labels (the last row); None if it never is."""
    if not rows:
        return None
    target = rows[-1].balanced
    return next((r.labels for r in rows if r.active <= target), None)


def _sd(values: Sequence[float]) -> float:
    return float(np.std(values)) if len(values) > 1 else 0.0


def chart_curves(
    by_policy: Mapping[Policy, Sequence[CampaignResult]],
) -> dict[str, list[tuple[int, float, float]]]:
    """Per policy and truth: (labels, mean misclassification over seeds, sd over seeds)."""
    n_points = min(len(r.points) for runs in by_policy.values() for r in runs)
    curves = {}
    names: tuple[tuple[Truth, str], ...] = (("crowd", "labels"), ("truth", "true pref."))
    for against, name in names:
        for policy, runs in by_policy.items():
            curves[f"{policy}, {name}"] = [
                (
                    round(np.mean([r.points[i].labels for r in runs])),
                    float(np.mean([_scores(r.points[i], against).misclassification for r in runs])),
                    _sd([_scores(r.points[i], against).misclassification for r in runs]),
                )
                for i in range(n_points)
            ]
    return curves


def verdict(rows: Sequence[Row]) -> str:
    """One sentence: how many labels active needs to match balanced with all of them."""
    if not rows:
        return "no checkpoint was reached"
    every = rows[-1].labels
    needed = labels_to_match(rows)
    target = rows[-1].balanced
    if needed is None:
        return (
            f"active never reaches balanced's misclassification with all {every} labels "
            f"({target:.3f}); with all of them it is at {rows[-1].active:.3f}"
        )
    share = needed / every
    return (
        f"active reaches balanced's misclassification with all {every} labels ({target:.3f}) "
        f"at {needed} labels ({share:.0%} of them)" + ("" if share <= 0.5 else ": not within half")
    )


def write_campaign_report(study: Study, directory: Path, *, seconds: float | None = None) -> Path:
    """``campaign.md``, a chart per crowd and the summary ``campaign.json`` in ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Active task choice: learning curves of whole campaigns",
        "",
        "Each campaign plays simulated annotators through the real hand-out, labels "
        "service and learn job (`planit crowd campaign`, docs/active.md), learning every "
        "100 labels, and scores the current model (PlanIt, `max`) on held-out rooms it never "
        "hands out. Misclassification is averaged over those rooms and then over seeds; "
        "the difference active - balanced is paired over (seed, room), with its standard "
        "error.",
        "",
    ]
    summary: dict[str, object] = {}
    for crowd, by_policy in study.items():
        runs = [r for policy_runs in by_policy.values() for r in policy_runs]
        first = runs[0]
        name = save(
            curve_chart(f"{crowd} crowd: misclassification by labels", chart_curves(by_policy)),
            directory,
            f"campaign-{crowd}.png",
        )
        lines += [
            f"## The `{crowd}` crowd",
            "",
            f"{first.train_rooms} rooms labelled ({first.trajectories} trajectories), "
            f"{first.test_rooms} held out; {first.spec.annotators} annotators "
            f"({first.spec.spammers:.0%} spammers), {len(by_policy['balanced'])} seeds.",
            "",
            f"![{crowd} crowd]({name})",
            "",
        ]
        entry: dict[str, object] = {"chart": name}
        for against, title in TRUTHS.items():
            rows = rows_of(by_policy, against)
            lines += [
                f"Misclassification {title}:",
                "",
                "| labels | balanced | active | active - balanced (paired se) |",
                "|---:|---:|---:|---:|",
                *(
                    f"| {r.labels} | {r.balanced:.3f} | {r.active:.3f} | "
                    f"{r.difference:+.3f} ({r.difference_se:.3f}) |"
                    for r in rows
                ),
                "",
                f"So, {title}, {verdict(rows)}.",
                "",
            ]
            entry[against] = {"verdict": verdict(rows), "rows": [r.__dict__ for r in rows]}
        lines += [
            "Learn jobs: "
            + ", ".join(
                f"{policy} {np.mean([r.learns for r in policy_runs]):.0f} per campaign, "
                f"{np.mean([r.learn_seconds for r in policy_runs]):.0f} s"
                for policy, policy_runs in by_policy.items()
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
        "Whole simulated campaigns through the real hand-out and learn job, `balanced` "
        "against `active` ([campaign.md](campaign.md) has the tables).",
        "",
    ]
    for crowd, entry in summary.items():
        lines += [f"![{crowd} crowd]({entry['chart']})", ""]
        lines += [
            f"- `{crowd}` crowd, {title}: {entry[against]['verdict']}."
            for against, title in TRUTHS.items()
        ]
        lines.append("")
    return lines
