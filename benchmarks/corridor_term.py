"""The corridor term under the exposure refit: Table I's protocol with and without it, paired.

    python benchmarks/corridor_term.py [--bedrooms 61] [--living-rooms 61] [--seed 0]
        [--crowd planit --crowd proxemic] [--spammers 0.1] [--cache FILE] [--plans]

The paper-size set of docs/evaluation.md, labelled in memory by
``options.relabel`` exactly as ``benchmarks/exposure_model.py`` does (same
rooms, trajectories and labels; ``--cache`` is the same pickle). For each
crowd and category it prints, within category (5 folds), PlanIt's
misclassification with the protocol's defaults (background, presence, planar
terms, MAP, the exposure refit) without and with the at-a-distance types'
corridor term (``Settings.corridor``, docs/learning.md), their paired
difference over rooms, TPP and GBM, and each variant's best aggregation's
paired margins over both; then cross category, PlanIt (max).

``--plans`` prints, instead, what the corridor does to a plan: in the watching room of
``tests/planning_fixtures.py``, the ``grid`` plan of a model learned from 8 living
rooms (:func:`planit.planning.simulated_model.learned_on_living_rooms`) without and
with the corridor, its length and its worst waypoint's cost under each crowd's true
preference, beside the shortest path's and the ``planit`` truth's own plan.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from planar_distance import (  # the benchmark beside this file
    add_paper_set_arguments,
    compare_two_cross,
    compare_two_within,
    sampled_rooms,
)

from planit.affordance.params import REFERENCE_PARAMS, AffordanceParams
from planit.evaluation.options import relabel
from planit.evaluation.protocol import CATEGORIES, Settings
from planit.planning.preference import plan
from planit.planning.simulated_model import learned_on_living_rooms
from planit.preferences import PREFERENCE_NAMES, get_preference

VARIANTS = {"without": False, "corridor": True}


def variants(seed: int) -> dict[str, Settings]:
    """The protocol's defaults without and with the corridor term."""
    return {name: Settings(seed=seed, corridor=on) for name, on in VARIANTS.items()}


def compare_plans() -> None:
    """Print each plan's length and its worst waypoint's cost under each crowd's truth."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the tests' hand-built room
    from tests.planning_fixtures import GOAL, START, WEIGHT, watching_room

    spec = watching_room()
    models: list[tuple[str, AffordanceParams, str]] = [
        ("shortest path", REFERENCE_PARAMS, "shortest"),
        ("learned, without the corridor", learned_on_living_rooms(8, seed=0), "grid"),
        ("learned, with the corridor", learned_on_living_rooms(8, seed=0, corridor=True), "grid"),
        ("the planit truth's own plan", REFERENCE_PARAMS, "grid"),
    ]
    print("model, plan length, worst waypoint's true cost: " + ", ".join(PREFERENCE_NAMES))
    for name, params, planner in models:
        path = plan(spec, params, START, GOAL, planner=planner, weight=WEIGHT, seed=3)
        worst = [float(get_preference(p)(path.path, spec).max()) for p in PREFERENCE_NAMES]
        print(f"  {name:32s} {path.length_m:5.2f} m  " + "  ".join(f"{c:.3f}" for c in worst))


def main() -> None:
    """Table I's protocol without and with the corridor term, or (``--plans``) the plans."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_paper_set_arguments(parser)
    parser.add_argument("--cache", type=Path)
    parser.add_argument("--plans", action="store_true", help="What it does to a plan.")
    args = parser.parse_args()
    if args.plans:
        compare_plans()
        return
    began = time.perf_counter()
    base = sampled_rooms(args.bedrooms, args.living_rooms, args.seed, args.cache)
    for preference in args.crowd or ["planit", "proxemic"]:
        rooms = relabel(base, spammers=args.spammers, preference=preference, seed=args.seed)
        print(f"crowd {preference!r}, {args.spammers:.0%} spammers, {len(rooms)} rooms")
        for category in CATEGORIES:
            compare_two_within(rooms, category, variants(args.seed), "without", args.seed)
            compare_two_cross(rooms, category, variants(args.seed), args.seed)
        print(f"  ({time.perf_counter() - began:.0f} s so far)", flush=True)


if __name__ == "__main__":
    main()
