"""Does EM keep the truth? The head pairs' poor recovery: the model, or the data?

    python benchmarks/manipulation_em_from_truth.py [--scenes 60] [--paths 8] [--seeds 0 1 2]
        [--exposure]

Per seed, the recovery benchmark's study (planit.manipulation.pipeline, the
in-family ``pairs`` crowd), fitted by EM twice with the note's distance term
N(r) (the truth's own family, so the truth is a point of the model): from the
usual starts, and from the true parameters. Printed: the objective (log
posterior per bad waypoint) of the truth itself, of EM's fit and of EM run from
the truth; and for each human pair, Pearson's correlation of learned and true
Ψ (planit.manipulation.recovery) and the pair's share of the responsibilities,
both ways. When EM from the truth climbs far above the truth's own objective
and ends where the usual fit does, the bad waypoints are not distributed like
the true Ψ (they are where paths went times where annotators' thresholds fell),
and no start or sampler tweak on its own makes EM recover Ψ there.

``--exposure`` asks the same of the service's fit, the exposure-normalised refit
(planit.manipulation.exposure) with the volume term: the refit from the note's fit (as
the service runs it) against the refit from the true parameters (in the volume form);
printed per pair with at least ``--min-share`` of either fit's responsibilities, the
Gaussian's mean g and Pearson's correlation both ways (docs/manipulation.md, "Where the
weak pairs go").
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from planit.manipulation import exposure
from planit.manipulation.baselines import split_scenes
from planit.manipulation.em import ConvergenceWarning, EMConfig, Prior, fit, fit_from
from planit.manipulation.params import pair_name
from planit.manipulation.pipeline import (
    bad_training_set,
    fit_study,
    simulate_study,
    study_exposure,
)
from planit.manipulation.recovery import all_pair_correlations
from planit.manipulation.simulator import TRUE_PARAMS


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--scenes", type=int, default=60)
    ap.add_argument("--paths", type=int, default=8)
    ap.add_argument("--test-share", type=float, default=0.3)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--exposure", action="store_true", help="the exposure refit (docstring)")
    ap.add_argument("--min-share", type=float, default=0.02)
    args = ap.parse_args()
    warnings.simplefilter("ignore", ConvergenceWarning)
    if args.exposure:
        refit_from_truth(args)
        return
    config = EMConfig(prior=Prior(5.0), volume=False)
    for seed in args.seeds:
        rng = np.random.default_rng(seed)
        study = simulate_study(rng, n_scenes=args.scenes, paths_per_scene=args.paths)
        train, _ = split_scenes(len(study.scenes), args.test_share, rng)
        data = bad_training_set(study, train)
        fitted, from_truth = fit(data, rng, config), fit_from(data, TRUE_PARAMS, config)
        scenes = [study.scenes[i] for i in train]
        r_fit = all_pair_correlations(scenes, fitted.params, TRUE_PARAMS)
        r_truth = all_pair_correlations(scenes, from_truth.params, TRUE_PARAMS)
        print(
            f"seed {seed}: objective of the truth {from_truth.trace[0]:.3f}, EM's fit "
            f"{fitted.objective:.3f}, EM from the truth {from_truth.objective:.3f}"
        )
        for a in sorted(r_fit):
            if "human" not in pair_name(a):
                continue
            share_fit = fitted.pair_weight[a] / fitted.pair_weight.sum()
            share_truth = from_truth.pair_weight[a] / from_truth.pair_weight.sum()
            print(
                f"  {pair_name(a):20s} Pearson fit {r_fit[a][0]:6.3f} (share {share_fit:.3f})"
                f"   from the truth {r_truth[a][0]:6.3f} (share {share_truth:.3f})"
            )


def refit_from_truth(args: argparse.Namespace) -> None:
    """The ``--exposure`` comparison (module docstring)."""
    config = EMConfig(prior=Prior(5.0), volume=True)
    truth = TRUE_PARAMS.replace(volume=True)
    for seed in args.seeds:
        rng = np.random.default_rng(seed)
        study = simulate_study(rng, n_scenes=args.scenes, paths_per_scene=args.paths)
        train, _ = split_scenes(len(study.scenes), args.test_share, rng)
        data, fitted = fit_study(study, train, rng, config, exposure=True)
        from_truth = exposure.fit(data, study_exposure(study, train), truth, config)
        scenes = [study.scenes[i] for i in train]
        hooks = [study.reachable[i] for i in train]
        r_fit = all_pair_correlations(scenes, fitted.params, TRUE_PARAMS, hooks)
        r_truth = all_pair_correlations(scenes, from_truth.params, TRUE_PARAMS, hooks)
        print(
            f"seed {seed}: objective of the truth {from_truth.trace[0]:.4f}, the refit "
            f"{fitted.objective:.4f}, the refit from the truth {from_truth.objective:.4f}"
        )
        share_fit = fitted.pair_weight / fitted.pair_weight.sum()
        share_truth = from_truth.pair_weight / from_truth.pair_weight.sum()
        for a in sorted(r_fit):
            if max(share_fit[a], share_truth[a]) < args.min_share:
                continue
            print(
                f"  {pair_name(a):20s} true g {TRUE_PARAMS.g[a]:.2f} m   refit: g "
                f"{fitted.params.g[a]:.2f} m, Pearson {r_fit[a][0]:6.3f}, share "
                f"{share_fit[a]:.3f}   from the truth: g {from_truth.params.g[a]:.2f} m, "
                f"Pearson {r_truth[a][0]:6.3f}, share {share_truth[a]:.3f}"
            )


if __name__ == "__main__":
    main()
