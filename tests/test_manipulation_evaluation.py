"""The manipulation evaluation: crowd scores, pooling over seeds, paired margins, the report."""

from __future__ import annotations

import numpy as np

from planit.evaluation.metrics import summarise
from planit.manipulation.evaluation import (
    LEARNED,
    StudySettings,
    crowd_median_scores,
    pool,
    report_lines,
    run_crowd,
)
from planit.manipulation.pipeline import simulate_study
from planit.segments import trajectory_score


def test_crowd_median_scores_are_each_paths_median_of_worst_segments() -> None:
    study = simulate_study(np.random.default_rng(1), n_scenes=4, paths_per_scene=3)
    medians = crowd_median_scores(study)
    assert [len(m) for m in medians] == [3, 3, 3, 3]
    for item, got in zip(study.labelled, np.concatenate(medians), strict=True):
        worst = [min({"bad": 1, "neutral": 3, "good": 5}[s.label] for s in segs)
                 for _, segs in item.labels]  # fmt: skip
        assert got == np.median(worst)
        assert worst == [trajectory_score(segs) for _, segs in item.labels]


def test_pool_keeps_every_scene_in_order() -> None:
    a, b = summarise([0.1, None, 0.3]), summarise([0.5])
    pooled = pool([a, b])
    assert pooled.values == (0.1, None, 0.3, 0.5)
    assert pooled.n == 3
    assert np.isclose(pooled.mean, 0.3)


def test_the_pooled_margin_is_the_per_scene_paired_difference() -> None:
    settings = StudySettings(
        seeds=(0, 1), n_scenes=9, paths_per_scene=4, reach="shoulder", crowds=("planit",)
    )
    result = run_crowd("planit", settings)
    rates = result.pooled["noise-free"]
    ours, distance = rates[LEARNED]["misclassification"], rates["distance"]["misclassification"]
    assert ours.n == distance.n <= 2 * 3  # 3 held-out scenes a seed, some may be undefined
    per_seed = [s["noise-free"][LEARNED]["misclassification"].values for s in result.per_seed]
    assert ours.values == tuple(v for seed in per_seed for v in seed)
    diffs = [d - o for d, o in zip(distance.values, ours.values, strict=True)
             if d is not None and o is not None]  # fmt: skip
    text = "\n".join(report_lines({"planit": result}, settings))
    assert f"Over distance-only: {np.mean(diffs):+.3f}" in text
    assert "clearance" not in text.split("###")[1]
