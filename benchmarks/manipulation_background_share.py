"""Where does the background component's responsibility go? By distance to a target and a head.

    python benchmarks/manipulation_background_share.py [--seed 0] [--scenes 60] [--paths 8]
        [--background uniform|rate|coverage]

The recovery benchmark's study (planit.manipulation.pipeline, ``pairs`` crowd,
its training scenes, prior strength 5, volume term on), fitted with a
background component (planit.manipulation.background). Printed: the fitted
share π₀; for bands of the distance from a bad waypoint to its nearest target
and to its nearest head, how many bad waypoints fall in the band and their mean
background responsibility; and the learned head pairs (docs/manipulation.md,
"A background component").
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from planit.manipulation.background import BACKGROUNDS
from planit.manipulation.baselines import split_scenes
from planit.manipulation.em import EMConfig, Prior, background_responsibility, e_step
from planit.manipulation.params import HUMAN_PAIR, N_PAIRS, pair_name
from planit.manipulation.pipeline import fit_study, simulate_study
from planit.manipulation.spec import Attribute

sys.path.insert(0, str(Path(__file__).resolve().parent))
from manipulation_coverage_rate import BANDS, nearest_distance  # the benchmark beside this file


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenes", type=int, default=60)
    ap.add_argument("--paths", type=int, default=8)
    ap.add_argument("--test-share", type=float, default=0.3)
    ap.add_argument("--background", choices=BACKGROUNDS, default="uniform")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    study = simulate_study(rng, n_scenes=args.scenes, paths_per_scene=args.paths)
    train, _ = split_scenes(len(study.scenes), args.test_share, rng)
    data, result = fit_study(
        study, train, rng, EMConfig(prior=Prior(5.0)), background=args.background
    )
    resp, _ = e_step(data, result.params, result.background_share)
    rho = background_responsibility(data, resp)
    nearest = nearest_distance(data)
    print(f"seed {args.seed}, {args.background}: π₀ = {result.background_share:.3f}")
    print(f"{'band (m)':12s} {'nearest target':>24s} {'nearest head':>24s}")
    head_rows = np.isin(data.pair, [a for a in range(N_PAIRS) if pair_name(a).endswith("head")])
    head = np.minimum.reduceat(np.where(head_rows, data.r, np.inf), data.starts)
    for lo, hi in BANDS:
        cells = []
        for d in (nearest, head):
            inside = (d >= lo) & (d < hi)
            mean = float(rho[inside].mean()) if inside.any() else float("nan")
            cells.append(f"n {int(inside.sum()):5d}, background {mean:.2f}")
        print(f"[{lo:.1f}, {hi:.1f})  {cells[0]:>24s} {cells[1]:>24s}")
    p = result.params
    for a in range(N_PAIRS):
        if HUMAN_PAIR[a] and pair_name(a).endswith(Attribute.human_head.value):
            print(
                f"  {pair_name(a):18s} g {p.g[a]:.3f}  sd {np.sqrt(p.s2[a]):.3f}  "
                f"kappa {p.kappa[a]:.2f}  eta {p.eta[a]:.4f}"
            )


if __name__ == "__main__":
    main()
