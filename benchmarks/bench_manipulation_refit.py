"""Seconds of the manipulation exposure refit: its closed-form gradient against a differenced one.

    python benchmarks/bench_manipulation_refit.py [--scenes 60] [--paths 8] [--seeds 0 1 2]

Per seed: a simulated study (planit.manipulation.pipeline.simulate_study, the `pairs`
crowd), the note's fit of its first 70 % of scenes, then the exposure-normalised refit
(planit.manipulation.exposure.fit) from that fit twice, once with the M-step's
closed-form gradient (the default) and once with L-BFGS-B differencing the objective.
Printed per seed: both refits' seconds and iterations, their ratio, and how far apart
their final log posteriors per waypoint are (the two reach the same optimum up to the
search's tolerance). Timings on a shared 2-core machine are noisy: read the ratio,
measured in the same run.
"""

from __future__ import annotations

import argparse

import numpy as np

from planit.manipulation import exposure
from planit.manipulation.em import EMConfig, Prior
from planit.manipulation.pipeline import fit_study, simulate_study, study_exposure


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--scenes", type=int, default=60)
    ap.add_argument("--paths", type=int, default=8)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = ap.parse_args()
    config = EMConfig(prior=Prior(5.0), volume=True)
    ratios = []
    print("seed  closed s  it   differenced s  it   ratio  |Δ objective| per waypoint")
    for seed in args.seeds:
        study = simulate_study(
            np.random.default_rng(seed), n_scenes=args.scenes, paths_per_scene=args.paths
        )
        train = range(int(0.7 * args.scenes))
        data, note = fit_study(study, train, np.random.default_rng(seed), config)
        x = study_exposure(study, train)
        closed = exposure.fit(data, x, note.params, config)
        differenced = exposure.fit(data, x, note.params, config, differenced=True)
        ratio = closed.seconds / differenced.seconds
        ratios.append(ratio)
        print(
            f"{seed:4d}  {closed.seconds:8.1f}  {closed.n_iter:3d}  "
            f"{differenced.seconds:13.1f}  {differenced.n_iter:3d}  {ratio:5.2f}  "
            f"{abs(closed.trace[-1] - differenced.trace[-1]):.1e}"
        )
    print(f"closed-form / differenced seconds, mean over seeds: {np.mean(ratios):.2f}")


if __name__ == "__main__":
    main()
