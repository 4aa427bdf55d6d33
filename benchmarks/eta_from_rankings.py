"""Diagnostic, not a feature: what PlanIt's η would rank like if learned from the rankings.

    python benchmarks/eta_from_rankings.py [--crowd planit] [--category living_room]
        [--seed 0] [--cache FILE]

The rooms and labels of ``benchmarks/planar_distance.py`` (same ``--cache``).
Within category, 5 folds: EM as the protocol fits it (planar close-proximity
terms on), then only η (one log-scale per component) is refitted on the
training rooms by Nelder-Mead on a pairwise logistic loss, log(1 + exp((log
c(T_better) - log c(T_worse)) / TEMPERATURE)) with c the max aggregation,
over every pair of a training room whose aggregated scores differ; every
other parameter stays EM's. Prints each fold's held-out misclassification
(PlanIt (max)) with EM's η and with the refitted one, then both over rooms
and their paired difference. It measures how much of what is left after the
planar terms is η (docs/learning.md); the temperature and the optimiser are
untuned first choices, and the η it finds are extreme.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from planar_distance import sampled_rooms
from scipy.optimize import minimize

from planit.affordance.densities import FloatArray
from planit.affordance.features import instances_of
from planit.affordance.model import point_log_terms
from planit.affordance.params import N_TYPES, AffordanceParams
from planit.evaluation.metrics import misclassification_rate, paired_difference, summarise
from planit.evaluation.options import relabel
from planit.evaluation.protocol import Room, Settings, category_folds, fit_rooms, truth

#: Scale of log-cost differences in the pairwise loss.
TEMPERATURE = 0.3
#: Keeps log c finite where a trajectory meets no instance's support.
LOG_EPS = 1e-12

#: Per room: each instance's type (I,), each trajectory's Ψ of every waypoint with every
#: instance (T, I), and the trajectories' aggregated scores.
Prepared = list[tuple[np.ndarray, list[FloatArray], FloatArray]]


def prepare(p: AffordanceParams, rooms: Sequence[Room]) -> Prepared:
    out: Prepared = []
    unit = p.replace(eta=np.where(p.eta > 0, 1.0, 0.0))
    for room in rooms:
        inst = instances_of(room.spec, presence=p.presence)
        # with every η 1 the priors are 1/I: add log I back to get Ψ itself
        psis = [
            np.exp(point_log_terms(t.waypoints[:, :2], inst, unit) + np.log(len(inst)))
            for t in room.trajectories
        ]
        out.append((inst.type_index, psis, np.array([truth(t) for t in room.trajectories])))
    return out


def max_costs(prepared: Prepared, eta: FloatArray) -> list[tuple[FloatArray, FloatArray]]:
    result = []
    for types, psis, scores in prepared:
        w = eta[types] / eta[types].sum()
        result.append((np.array([np.max(psi @ w) for psi in psis]), scores))
    return result


def pairwise_loss(prepared: Prepared, eta: FloatArray) -> float:
    total, n = 0.0, 0
    for c, s in max_costs(prepared, eta):
        log_c = np.log(c + LOG_EPS)
        better = s[None, :] > s[:, None]  # [i, j]: T_j scored above T_i
        gap = (log_c[None, :] - log_c[:, None])[better] / TEMPERATURE
        total += float(np.logaddexp(0.0, gap).sum())
        n += int(better.sum())
    return total / max(n, 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--crowd", default="planit", choices=("planit", "proxemic"))
    parser.add_argument("--category", default="living_room", choices=("bedroom", "living_room"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--spammers", type=float, default=0.1)
    parser.add_argument("--cache", type=Path)
    args = parser.parse_args()
    base = sampled_rooms(61, 61, args.seed, args.cache)
    rooms = relabel(base, spammers=args.spammers, preference=args.crowd, seed=args.seed)
    # As measured: the paper's mixture, no corridor term.
    settings = Settings(seed=args.seed, exposure=False, corridor=False)
    folds = category_folds(rooms, args.category, settings, args.seed)
    em_values: list[float | None] = []
    ranked_values: list[float | None] = []
    for f, test in enumerate(folds):
        training = [r for g, fold in enumerate(folds) if g != f for r in fold]
        p = fit_rooms(training, settings, seed=args.seed + f)
        on = np.flatnonzero(p.eta > 0)
        train_prep, test_prep = prepare(p, training), prepare(p, test)

        def objective(x: FloatArray, prep: Prepared = train_prep, on: np.ndarray = on) -> float:
            eta = np.zeros(N_TYPES)
            eta[on] = np.exp(x)
            return pairwise_loss(prep, eta)

        fitted = minimize(objective, np.log(p.eta[on]), method="Nelder-Mead",
                          options={"maxiter": 600, "xatol": 1e-3, "fatol": 1e-6})  # fmt: skip
        eta = np.zeros(N_TYPES)
        eta[on] = np.exp(fitted.x)
        eta /= eta.sum()
        em = summarise([misclassification_rate(c, s) for c, s in max_costs(test_prep, p.eta)])
        ranked = summarise([misclassification_rate(c, s) for c, s in max_costs(test_prep, eta)])
        em_values += em.values
        ranked_values += ranked.values
        print(f"fold {f}: EM's η {em.mean:.3f}, refitted η {ranked.mean:.3f}; η {np.round(eta, 3)}")
    a, b = summarise(em_values), summarise(ranked_values)
    d = paired_difference(a, b)
    print(f"{args.crowd}, {args.category}, PlanIt (max): EM's η {a}, refitted η {b}, "
          f"EM - refitted {d.mean:+.3f} (paired se {d.se:.3f}, {d.n} rooms)")  # fmt: skip


if __name__ == "__main__":
    main()
