"""Manipulation recovery and ranking: simulate a crowd on held-object paths, fit EM, compare.

    python benchmarks/recovery_manipulation.py [--scenes 60] [--paths 8] [--annotators 30]
        [--labels-per 3] [--noise 0.1] [--bad-share 0.1] [--prior-strength 5]
        [--preference pairs|clearance] [--test-share 0.3] [--seeds 0 1 2] [--note-distance]
        [--reach shoulder|ik] [--coverage] [--background coverage|uniform|rate] [--no-exposure]

Per seed: scenes (planit.manipulation.generator, held kinds in turn: knife,
glass of water, hot mug) get ``--paths`` diverse paths each; simulated
annotators (planit.manipulation.simulator) label them under the true
preference; the bad segments of the training scenes (k = 10 waypoints each)
are fitted by EM (planit.manipulation.pipeline). Printed:

- (``pairs`` only) per attribute pair with data (its summed responsibility
  at least ``--min-share`` of the bad waypoints, mean over seeds), Pearson's
  and Spearman's correlation of learned and true Ψ over the training scenes'
  reachable workspace cells x six fixed held axes (planit.manipulation.recovery);
- on the held-out scenes, misclassification and nDCG@all of the learned cost
  (max, mean and logsum1p aggregations) and of the baselines
  (planit.manipulation.baselines) against the noise-free truth; with the
  learned (max) minus distance-only difference, paired over scenes.

``--coverage`` weights each bad row by 1 / the coverage density of its pair
(planit.manipulation.coverage); with it the principled distance term is the
note's N(r) (``--note-distance``), since the coverage already counts the volume.
``--background`` adds a background component to the mixture, a density of the
scene's labelled waypoints (``coverage``), uniform over its reachable workspace
(``uniform``), or uniform with each bad waypoint weighted by 1 / its coverage
(``rate``) (planit.manipulation.background; not with ``--note-distance``); its share
π₀ is printed per seed. Unless ``--no-exposure`` (or with ``--coverage`` or
``--background``, which it does not combine with), the fit is then refitted by the
exposure-normalised EM (planit.manipulation.exposure), as the service does.

Each seed's row, then the mean over seeds. About 8 s per seed with the refit (25 s for
the default three).
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np

from planit.evaluation.metrics import paired_difference
from planit.manipulation.background import BACKGROUNDS
from planit.manipulation.baselines import BASELINES, evaluate_methods, learned_method, split_scenes
from planit.manipulation.em import EMConfig, Prior
from planit.manipulation.params import N_PAIRS, pair_name
from planit.manipulation.pipeline import fit_study, simulate_study
from planit.manipulation.recovery import all_pair_correlations
from planit.manipulation.simulator import MANIPULATION_BAD_SHARE, PREFERENCES, TRUE_PARAMS


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--scenes", type=int, default=60)
    ap.add_argument("--paths", type=int, default=8)
    ap.add_argument("--annotators", type=int, default=30)
    ap.add_argument("--labels-per", type=int, default=3)
    ap.add_argument("--noise", type=float, default=0.1)
    ap.add_argument("--bad-share", type=float, default=MANIPULATION_BAD_SHARE)
    ap.add_argument("--prior-strength", type=float, default=5.0)
    ap.add_argument("--preference", choices=sorted(PREFERENCES), default="pairs")
    ap.add_argument("--test-share", type=float, default=0.3)
    ap.add_argument("--min-share", type=float, default=0.02)
    ap.add_argument(
        "--note-distance",
        action="store_true",
        help="the note's distance term N(r), not the density in space N(r) / (4 pi r^2)",
    )
    ap.add_argument(
        "--reach",
        choices=["shoulder", "ik"],
        default="shoulder",
        help="paths (and recovery cells) reachable by the shoulder annulus or by PR2 IK",
    )
    ap.add_argument(
        "--coverage",
        action="store_true",
        help="weight bad rows by 1 / the coverage density of all labelled waypoints",
    )
    ap.add_argument(
        "--background",
        choices=BACKGROUNDS,
        default=None,
        help="a background component: the labelled waypoints' density, uniform, "
        "or uniform with 1/coverage weights",
    )
    ap.add_argument(
        "--exposure",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="refit as rates over where the held object was seen (planit.manipulation.exposure;"
        " the service's default; left out with --coverage or --background)",
    )
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = ap.parse_args()
    began = time.perf_counter()
    pearson: dict[int, list[float]] = defaultdict(list)
    spearman: dict[int, list[float]] = defaultdict(list)
    shares = np.zeros(N_PAIRS)
    ranking: dict[str, list[tuple[float, float]]] = defaultdict(list)
    per_seed_pearson: list[dict[int, float]] = []
    for seed in args.seeds:
        rng = np.random.default_rng(seed)
        study = simulate_study(
            rng,
            n_scenes=args.scenes,
            paths_per_scene=args.paths,
            preference=args.preference,
            annotators=args.annotators,
            labels_per_path=args.labels_per,
            noise=args.noise,
            bad_share=args.bad_share,
            reach=args.reach,
        )
        train, test = split_scenes(len(study.scenes), args.test_share, rng)
        data, result = fit_study(
            study,
            train,
            rng,
            EMConfig(prior=Prior(args.prior_strength), volume=not args.note_distance),
            coverage=args.coverage,
            background=args.background,
            exposure=args.exposure and not args.coverage and args.background is None,
        )
        learned = result.params
        print(
            f"seed {seed}: {len(study.scenes)} scenes x {args.paths} paths, {len(train)} train / "
            f"{len(test)} test; {data.n_waypoints} bad waypoints; EM {result.n_iter} iterations, "
            f"converged {result.converged}, {result.seconds:.1f} s"
            + (f"; background share {result.background_share:.3f}" if args.background else "")
        )
        shares += result.pair_weight / result.pair_weight.sum() / len(args.seeds)
        if args.preference == "pairs":
            train_scenes = [study.scenes[i] for i in train]
            hooks = [study.reachable[i] for i in train]
            correlations = all_pair_correlations(train_scenes, learned, TRUE_PARAMS, hooks)
            for a, (p, s, _) in correlations.items():
                pearson[a].append(p)
                spearman[a].append(s)
            per_seed_pearson.append({a: v[0] for a, v in correlations.items()})
        methods = {
            "learned (max)": learned_method(learned, "max"),
            "learned (mean)": learned_method(learned, "mean"),
            "learned (logsum1p)": learned_method(learned, "logsum1p"),
            **BASELINES,
        }
        if args.preference == "pairs":
            methods["truth (max)"] = learned_method(TRUE_PARAMS, "max")
        report = evaluate_methods(
            [study.scenes[i] for i in test],
            [study.paths[i] for i in test],
            [study.scores[i] for i in test],
            methods,
        )
        for name, metrics in report.items():
            ranking[name].append((metrics["misclassification"].mean, metrics["ndcg@all"].mean))
        gap = paired_difference(
            report["distance"]["misclassification"], report["learned (max)"]["misclassification"]
        )
        ranking["distance - learned (max)"].append((gap.mean, float("nan")))
    if args.preference == "pairs":
        print(
            f"\n{'pair':22s} {'share':>6s} {'pearson':>8s} {'spearman':>9s} "
            f"{'pearson per seed':>22s}   (mean over seeds)"
        )
        for a in sorted(pearson):
            mark = "" if shares[a] >= args.min_share else "   (little data)"
            per = " ".join(f"{s.get(a, float('nan')):6.3f}" for s in per_seed_pearson)
            print(
                f"{pair_name(a):22s} {shares[a]:6.3f} {np.nanmean(pearson[a]):8.3f} "
                f"{np.nanmean(spearman[a]):9.3f} {per:>22s}{mark}"
            )
    print(f"\n{'method':26s} {'misclass. per seed':>28s} {'mean':>6s} {'nDCG@all':>9s}")
    for name, rows in ranking.items():
        per = " ".join(f"{m:.3f}" for m, _ in rows)
        mean_m, mean_n = np.mean([m for m, _ in rows]), np.mean([n for _, n in rows])
        print(f"{name:26s} {per:>28s} {mean_m:6.3f} {mean_n:9.3f}")
    print(f"\n{time.perf_counter() - began:.0f} s")


if __name__ == "__main__":
    main()
