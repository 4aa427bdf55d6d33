"""How broad is the bad rate? Bad rows against all labelled waypoints, by distance to a target.

    python benchmarks/manipulation_coverage_rate.py [--seed 0] [--scenes 60] [--paths 8]

The recovery benchmark's study (planit.manipulation.pipeline, ``pairs`` crowd,
its training scenes): for each band of the distance from a waypoint to its
nearest target, how many bad waypoints (k = 10 per bad segment) and how many
labelled waypoints (every waypoint of every path) fall in it, and their ratio
per label. A ratio that falls slowly with distance is a broad bad rate, which
coverage weights (planit.manipulation.coverage) turn into a broad learned Ψ
(docs/manipulation.md, "Correcting for coverage").
"""

from __future__ import annotations

import argparse

import numpy as np

from planit.manipulation.baselines import split_scenes
from planit.manipulation.em import TrainingSet
from planit.manipulation.pipeline import bad_training_set, coverage_training_set, simulate_study

#: Bands of the distance to the nearest target, m.
BANDS = [(0.0, 0.2), (0.2, 0.3), (0.3, 0.4), (0.4, 0.6), (0.6, np.inf)]


def nearest_distance(data: TrainingSet) -> np.ndarray:
    """Each waypoint's distance to its nearest instance, (W,)."""
    return np.asarray(np.minimum.reduceat(data.r, data.starts))


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenes", type=int, default=60)
    ap.add_argument("--paths", type=int, default=8)
    ap.add_argument("--labels-per", type=int, default=3)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    study = simulate_study(
        rng, n_scenes=args.scenes, paths_per_scene=args.paths, labels_per_path=args.labels_per
    )
    train, _ = split_scenes(len(study.scenes), 0.3, rng)
    bad = nearest_distance(bad_training_set(study, train))
    cover = nearest_distance(coverage_training_set(study, train))
    for lo, hi in BANDS:
        b = int(((bad >= lo) & (bad < hi)).sum())
        c = int(((cover >= lo) & (cover < hi)).sum())
        print(
            f"nearest target {lo:.1f}-{hi:.1f} m: bad {b:5d} ({b / len(bad):.2f}), labelled "
            f"{c:6d} ({c / len(cover):.2f}), bad per labelled waypoint and label "
            f"{b / max(c, 1) / args.labels_per:.3f}"
        )


if __name__ == "__main__":
    main()
