"""The evaluation report's manipulation table: the learned cost against the baselines.

For each simulated crowd (:data:`CROWDS`: the in-family ``planit`` crowd, which
judges by the attribute-pair truth, and the out-of-family ``clearance`` crowd)
and each seed, one study (:func:`planit.manipulation.pipeline.simulate_study`:
scenes, diverse paths, the crowd's labels) is split over scenes, EM is fitted
on the training scenes' bad waypoints, and every method ranks the paths of
each held-out scene (:func:`planit.manipulation.baselines.evaluate_methods`).

Two ground truths per held-out path: the noise-free score of the crowd's true
cost (what the recovery benchmark uses), and the median of its annotators'
scores (what navigation's report uses, :mod:`planit.evaluation.scores`).

The seeds' held-out scenes are pooled: a method's misclassification is the mean
over all of them with its standard error over scenes, and the margin of the
learned cost over a baseline is paired over the same scenes (per scene the
baseline's misclassification minus the learned one's; its mean and sample
sd / sqrt(n), :func:`planit.evaluation.metrics.paired_difference`), as in
navigation's report. Per-seed margins are printed too: a seed is an independent
study, so their spread shows how much one study's answer can move.

Run ``python -m planit.manipulation.evaluation --report docs/evaluation``; it
writes ``manipulation.md`` there and does not touch ``report.md``.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planit.evaluation.metrics import Summary, paired_difference, summarise
from planit.evaluation.scores import aggregate_scores, annotator_score
from planit.manipulation.baselines import (
    BASELINES,
    Method,
    evaluate_methods,
    learned_method,
    split_scenes,
)
from planit.manipulation.em import EMConfig, Prior
from planit.manipulation.pipeline import ReachKind, Study, fit_study, simulate_study

#: Report name -> the simulator's preference the crowd judges by.
CROWDS: dict[str, str] = {"planit": "pairs", "clearance": "clearance"}
#: The ground truths: noise-free scores of the true cost, the annotators' median score.
TRUTHS: dict[str, str] = {
    "noise-free": "the noise-free score of the crowd's true cost",
    "crowd median": "the median of the path's annotators' scores (as navigation)",
}
LEARNED = "learned (max)"
#: What the report calls each method.
DISPLAY: dict[str, str] = {
    LEARNED: "learned, max over waypoints",
    "distance": "distance-only (closest approach to any target)",
    "distance_people": "distance to people only",
    "rules": "hand-written rules (waypoints breaking a rule)",
}
#: How the report names each reachability hook.
REACH_NAMES: dict[str, str] = {
    "ik": "reachable by the PR2 arm's inverse kinematics",
    "shoulder": "reachable by the shoulder annulus",
}
#: The issue's bar: the learned cost beats distance-only by this much misclassification.
BAR = 0.05


@dataclass(frozen=True)
class StudySettings:
    """One run of the manipulation evaluation; recorded in its report."""

    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    n_scenes: int = 60
    paths_per_scene: int = 8
    test_share: float = 0.3
    prior_strength: float = 5.0
    #: The paths the PR2's arm can follow (pybullet IK lattice), not the shoulder annulus:
    #: the report is about paths a robot could carry; the lattice costs a minute or two once.
    reach: ReachKind = "ik"
    crowds: tuple[str, ...] = tuple(CROWDS)
    #: Weight bad rows by 1 / their pair's coverage density (planit.manipulation.coverage);
    #: off by default (docs/manipulation.md). With it the distance term is the note's N(r).
    coverage: bool = False
    #: Refit as rates over where the held object was seen (planit.manipulation.exposure), as
    #: the service does (PLANIT_LEARN_EXPOSURE): it ranked better on both crowds
    #: (docs/manipulation.md). Not with ``coverage``.
    exposure: bool = True


@dataclass
class CrowdResult:
    """One crowd's results: truth -> method -> metric -> summary over the pooled held-out
    scenes, and per seed truth -> method -> metric -> summary over that seed's scenes."""

    pooled: dict[str, dict[str, dict[str, Summary]]] = field(default_factory=dict)
    per_seed: list[dict[str, dict[str, dict[str, Summary]]]] = field(default_factory=list)
    seconds: float = 0.0


def crowd_median_scores(study: Study) -> list[np.ndarray]:
    """Per scene, each path's median annotator score (annotator score: their worst segment)."""
    out: list[list[float]] = [[] for _ in study.scenes]
    for item in study.labelled:  # in scene order, each scene's paths in order
        out[item.scene].append(aggregate_scores([annotator_score(s) for _, s in item.labels]))
    return [np.asarray(v) for v in out]


def evaluate_study(
    study: Study, test: Sequence[int], methods: Mapping[str, Method]
) -> dict[str, dict[str, dict[str, Summary]]]:
    """truth -> method -> metric -> summary over the held-out scenes ``test``."""
    medians = crowd_median_scores(study)
    scenes = [study.scenes[i] for i in test]
    paths = [study.paths[i] for i in test]
    return {
        truth: evaluate_methods(scenes, paths, [scores[i] for i in test], methods)
        for truth, scores in (("noise-free", study.scores), ("crowd median", medians))
    }


def pool(summaries: Sequence[Summary]) -> Summary:
    """One summary over the environments of all of ``summaries``, in order."""
    return summarise([v for s in summaries for v in s.values])


def run_crowd(crowd: str, settings: StudySettings) -> CrowdResult:
    """Every seed's study for ``crowd`` (a key of :data:`CROWDS`), scored and pooled."""
    began = time.perf_counter()
    result = CrowdResult()
    for seed in settings.seeds:
        rng = np.random.default_rng(seed)
        study = simulate_study(
            rng,
            n_scenes=settings.n_scenes,
            paths_per_scene=settings.paths_per_scene,
            preference=CROWDS[crowd],
            reach=settings.reach,
        )
        train, test = split_scenes(len(study.scenes), settings.test_share, rng)
        config = EMConfig(prior=Prior(settings.prior_strength), volume=not settings.coverage)
        _, fitted = fit_study(
            study,
            train,
            rng,
            config,
            coverage=settings.coverage,
            exposure=settings.exposure and not settings.coverage,
        )
        methods = {LEARNED: learned_method(fitted.params, "max"), **BASELINES}
        result.per_seed.append(evaluate_study(study, test, methods))
    for truth in TRUTHS:
        result.pooled[truth] = {
            m: {
                metric: pool([s[truth][m][metric] for s in result.per_seed])
                for metric in result.per_seed[0][truth][m]
            }
            for m in result.per_seed[0][truth]
        }
    result.seconds = time.perf_counter() - began
    return result


def _cell(s: Summary) -> str:
    if s.n == 0:
        return "n/a"
    return f"{s.mean:.3f} ({s.se:.3f})" if math.isfinite(s.se) else f"{s.mean:.3f}"


def _margin(ours: Summary, other: Summary) -> Summary:
    """``other`` minus ``ours`` per scene: positive when ours misclassifies less."""
    return paired_difference(other, ours)


def _margin_text(d: Summary) -> str:
    if d.n == 0:
        return "n/a"
    if not math.isfinite(d.se) or d.se <= 0:
        return f"{d.mean:+.3f} (paired se n/a), {d.n} scenes"
    return f"{d.mean:+.3f} (paired se {d.se:.3f}), margin/se {d.mean / d.se:.1f}, {d.n} scenes"


def crowd_lines(crowd: str, result: CrowdResult, settings: StudySettings) -> list[str]:
    """The Markdown of one crowd: a table per ground truth, margins, per-seed margins."""
    lines = [f"### The `{crowd}` crowd (judging by `{CROWDS[crowd]}`)", ""]
    for truth, what in TRUTHS.items():
        by_method = result.pooled[truth]
        lines += [
            f"Ground truth: {what}.",
            "",
            "| method | misclassification (se) | nDCG (se) |",
            "|---|---|---|",
            *[
                f"| {DISPLAY.get(m, m)} | {_cell(r['misclassification'])} "
                f"| {_cell(r['ndcg@all'])} |"
                for m, r in by_method.items()
            ],
            "",
        ]
        rates = {m: r["misclassification"] for m, r in by_method.items()}
        baselines = [m for m in rates if m != LEARNED and rates[m].n > 0]
        best = min(baselines, key=lambda m: rates[m].mean)
        to_distance = _margin(rates[LEARNED], rates["distance"])
        verdict = "meets" if to_distance.mean >= BAR else "does not meet"
        low = to_distance.mean - 2 * to_distance.se
        lines += [
            f"- Over distance-only: {_margin_text(to_distance)}; in the mean it {verdict} the "
            f"issue's bar (≥ {BAR}); mean - 2 paired se = {low:+.3f}.",
            f"- Over the best baseline ({DISPLAY.get(best, best)}): "
            f"{_margin_text(_margin(rates[LEARNED], rates[best]))}.",
        ]
        per_seed = []
        for seed, s in zip(settings.seeds, result.per_seed, strict=True):
            r = {m: v["misclassification"] for m, v in s[truth].items()}
            b = min((m for m in r if m != LEARNED and r[m].n > 0), key=lambda m: r[m].mean)
            per_seed.append(
                f"seed {seed}: {_margin(r[LEARNED], r['distance']).mean:+.3f} "
                f"/ {_margin(r[LEARNED], r[b]).mean:+.3f} ({b})"
            )
        lines += ["- Per seed, over distance-only / over that seed's best baseline: "
                  + "; ".join(per_seed) + ".", ""]  # fmt: skip
    return lines


def report_lines(results: Mapping[str, CrowdResult], settings: StudySettings) -> list[str]:
    """The whole manipulation section as Markdown lines."""
    seconds = sum(r.seconds for r in results.values())
    n_test = max(1, round(settings.n_scenes * settings.test_share))
    lines = [
        "## Manipulation: the learned cost against the baselines",
        "",
        f"Simulated studies (`planit.manipulation.evaluation`, {seconds:.0f} s): per crowd and "
        f"seed ({', '.join(map(str, settings.seeds))}), {settings.n_scenes} scenes x "
        f"{settings.paths_per_scene} paths ({REACH_NAMES[settings.reach]}), 30 annotators, "
        f"3 labels a path, 10 % label noise; EM (prior strength {settings.prior_strength:g}"
        f"{', coverage weights, the note N(r)' if settings.coverage else ''}"
        f"{', then the exposure refit' if settings.exposure and not settings.coverage else ''}) "
        f"on the bad waypoints of {settings.n_scenes - n_test} training scenes, every method "
        f"scored on the other {n_test}. Misclassification (lower is better, chance 0.5) and "
        "nDCG over the full list, within each held-out scene, then the mean over the "
        f"{n_test * len(settings.seeds)} held-out scenes of all seeds with its standard error "
        "over scenes (a scene whose paths all score alike has no misclassification and is "
        "left out, hence n below). Margins: per scene the baseline's misclassification minus "
        "the learned one's, their mean and paired se over the same scenes. The best baseline "
        "is picked on the scenes its margin is measured on, which flatters it a little (and "
        "so makes the margin over it conservative).",
        "",
    ]
    for crowd, result in results.items():
        lines += crowd_lines(crowd, result, settings)
    return lines


def write_manipulation_report(directory: Path, settings: StudySettings) -> Path:
    """Every crowd of ``settings`` (:func:`run_crowd`), written to ``directory/manipulation.md``."""
    results = {crowd: run_crowd(crowd, settings) for crowd in settings.crowds}
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "manipulation.md"
    body = report_lines(results, settings)[1:]  # the section's own heading becomes the title
    path.write_text("\n".join(["# Evaluation: manipulation", *body]))
    return path


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--report", type=Path, required=True, help="directory for manipulation.md")
    defaults = StudySettings()
    ap.add_argument("--seeds", type=int, nargs="+", default=list(defaults.seeds))
    ap.add_argument("--scenes", type=int, default=defaults.n_scenes)
    ap.add_argument("--paths", type=int, default=defaults.paths_per_scene)
    ap.add_argument("--reach", choices=["shoulder", "ik"], default=defaults.reach)
    ap.add_argument("--crowd", choices=list(CROWDS), action="append", dest="crowds")
    ap.add_argument(
        "--coverage", action="store_true", help="coverage-weighted EM (the note's N(r))"
    )
    ap.add_argument(
        "--exposure",
        action=argparse.BooleanOptionalAction,
        default=defaults.exposure,
        help="refit as rates over where the held object was seen (not with --coverage)",
    )
    args = ap.parse_args(argv)
    settings = StudySettings(
        seeds=tuple(args.seeds),
        n_scenes=args.scenes,
        paths_per_scene=args.paths,
        reach=args.reach,
        crowds=tuple(args.crowds or CROWDS),
        coverage=args.coverage,
        exposure=args.exposure,
    )
    print(f"wrote {write_manipulation_report(args.report, settings)}")


if __name__ == "__main__":
    main()
