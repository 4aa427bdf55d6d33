"""Beyond the note: the attribute pairs fitted as rates over where the held object was seen.

The navigation model's exposure-normalised EM (:mod:`planit.affordance.exposure`, whose
docstring has the derivation) for the manipulation pairs: bad waypoints are read as a
thinning of every waypoint of every labelled path (the exposure), marked at the rate
Σ_i η_pair(i) Ψ_pair(i)(t), so each instance's prior is normalised by its exposure mass
Z_i(θ), the weighted mean of Ψ_i over its scene's labelled waypoints, instead of by 1:

    log p(t | E) = log Σ_i η Ψ_i(t) - log Σ_{i∈E} η Z_i(θ).

The paper's model reads the density of bad waypoints as the preference, so where the
sampled paths went leaks into the learned cost (docs/manipulation.md measured it: EM
started at the truth walks away from it). The E-step is :func:`em.e_step` with the masses
in place of the instance counts; each pair's factors are refitted by L-BFGS-B on its part
of the expected log posterior (the same pseudo-waypoints as priors) with its closed-form
gradient (:func:`pair_objective`), the other pairs and η held; then η by
:func:`em.update_eta` with the masses. Each step is kept only if it does not lower the
objective, so the log posterior never decreases. No background component.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize
from scipy.special import betaln, digamma, i0e
from threadpoolctl import threadpool_limits

from planit.affordance.closed_forms import BETA_SHAPE_MAX, bessel_ratio
from planit.affordance.densities import LOG_2PI, FloatArray
from planit.affordance.exposure import log_sum_by_runs
from planit.manipulation.densities import log_shell, pair_features
from planit.manipulation.em import (
    LOG1H,
    LOGH,
    MIN_PAIR_WEIGHT,
    ONE,
    R1,
    R2,
    X0,
    X1,
    ConvergenceWarning,
    EMConfig,
    FitResult,
    TrainingSet,
    e_step,
    log_prior,
    pair_q,
    pseudo_statistics,
    statistics,
    update_eta,
)
from planit.manipulation.model import Instances
from planit.manipulation.params import HUMAN_PAIR, N_PAIRS, PairParams

IntArray = NDArray[np.int64]

#: Every how many labelled waypoints one enters the exposure (as for navigation).
EXPOSURE_STRIDE = 2
#: The refit stops when its objective gains less than this per waypoint (EMConfig.tol, at
#: least), as the navigation refit does.
EXPOSURE_TOL = 1e-5
#: Fixed-point steps of η (EMConfig.eta_steps, at least): exposure masses are far from 1.
ETA_STEPS = 50
#: Bounds of the M-step's search.
LOG_KAPPA_RANGE = (math.log(1e-4), math.log(500.0))
G_RANGE_M = (0.0, 2.0)
LOG_SHAPE_RANGE = (math.log(0.05), math.log(BETA_SHAPE_MAX))
S2_MAX_M2 = 1.0
Q_RTOL = 1e-12
#: BLAS threads during the refit. Its searches are over 4-6 numbers, so threads buy nothing
#: and, with another busy process on the machine (the web server beside the learn job), cost
#: a lot: L-BFGS-B's threaded BLAS calls wait on each other, and with the other core busy
#: one refit took 8.7-15.2 s with the default threads against 3.2-3.5 s with one; on an idle
#: machine both took 3.4 s (docs/manipulation.md).
REFIT_BLAS_THREADS = 1


@dataclass(frozen=True)
class Exposure:
    """Every instance's exposure rows, by pair: features ``r``, ``hbar`` (Q,), ``x`` (Q, 2),
    the weight of each row (Q,), and per pair the start of each instance's run (``runs[a]``)
    with that instance's scene (``run_scene[a]``); ``log_scene_weight`` (S,) is the log of
    each scene's total exposure weight."""

    r: FloatArray
    hbar: FloatArray
    x: FloatArray
    weight: FloatArray
    pair_rows: tuple[slice, ...]
    runs: tuple[IntArray, ...]
    run_scene: tuple[IntArray, ...]
    log_scene_weight: FloatArray
    n_scenes: int


def exposure_of(
    instances: Sequence[Instances],
    seen_positions: Sequence[FloatArray],
    seen_axes: Sequence[FloatArray],
    seen_weight: Sequence[FloatArray],
    *,
    stride: int = EXPOSURE_STRIDE,
) -> Exposure:
    """The exposure of each scene s (indices as the training set's): its labelled waypoints'
    positions and axes (M_s, 3) with their weights (M_s,) (how many labels saw each), every
    ``stride``-th of them."""
    if stride < 1:
        raise ValueError(f"stride must be at least 1, got {stride}")
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("r", "h", "x", "w", "pair", "inst")}
    log_weight = np.full(len(instances), -np.inf)
    inst_scene: list[int] = []
    for s, inst in enumerate(instances):
        positions = np.asarray(seen_positions[s], dtype=float).reshape(-1, 3)[::stride]
        axes = np.asarray(seen_axes[s], dtype=float).reshape(-1, 3)[::stride]
        weight = np.asarray(seen_weight[s], dtype=float)[::stride]
        first = len(inst_scene)
        inst_scene += [s] * len(inst)
        if len(inst) == 0 or len(positions) == 0:
            continue
        log_weight[s] = math.log(float(weight.sum()))
        r, hbar, x = pair_features(positions, axes, inst.position, inst.height)
        rows["r"].append(r.ravel())
        rows["h"].append(hbar.ravel())
        rows["x"].append(x.reshape(-1, 2))
        rows["w"].append(np.repeat(weight, len(inst)))
        rows["pair"].append(np.tile(inst.pair, len(positions)))
        rows["inst"].append(np.tile(np.arange(first, first + len(inst)), len(positions)))
    empty = not rows["r"]
    cat = {k: (np.zeros(0) if empty else np.concatenate(v)) for k, v in rows.items()}
    pair = cat["pair"].astype(np.int64)
    inst_all = cat["inst"].astype(np.int64)
    order = np.lexsort((inst_all, pair))
    pair, inst_all = pair[order], inst_all[order]
    bounds = np.searchsorted(pair, np.arange(N_PAIRS + 1))
    scene_of = np.asarray(inst_scene, dtype=np.int64)
    pair_rows, runs, run_scene = [], [], []
    for a in range(N_PAIRS):
        cols = slice(int(bounds[a]), int(bounds[a + 1]))
        mine = inst_all[cols]
        starts = np.flatnonzero(np.r_[True, mine[1:] != mine[:-1]]) if len(mine) else mine
        pair_rows.append(cols)
        runs.append(starts.astype(np.int64))
        run_scene.append(scene_of[mine[starts]] if len(mine) else mine)
    return Exposure(
        r=cat["r"][order],
        hbar=cat["h"][order],
        x=(np.zeros((0, 2)) if empty else cat["x"])[order],
        weight=cat["w"][order],
        pair_rows=tuple(pair_rows),
        runs=tuple(runs),
        run_scene=tuple(run_scene),
        log_scene_weight=log_weight,
        n_scenes=len(instances),
    )


def _pair_masses(x: Exposure, a: int, p: PairParams) -> FloatArray:
    """Σ_i Z_i over each scene's instances of pair a, (S,)."""
    rows = x.pair_rows[a]
    if rows.stop == rows.start:
        return np.zeros(x.n_scenes)
    v = _log_psi_one(x.r[rows], x.hbar[rows], x.x[rows], p, a)
    log_sums, _, _ = log_sum_by_runs(v, x.weight[rows], x.runs[a])
    scenes = x.run_scene[a]
    z = np.exp(log_sums - x.log_scene_weight[scenes])
    return np.bincount(scenes, weights=z, minlength=x.n_scenes).astype(float)


def masses(x: Exposure, p: PairParams) -> FloatArray:
    """Σ_i Z_i(θ) over each scene's instances of each pair, (S, P): the scenes' normalisers."""
    return np.stack([_pair_masses(x, a, p) for a in range(N_PAIRS)], axis=1)


def rated(data: TrainingSet, x: Exposure, p: PairParams) -> TrainingSet:
    """``data`` with the exposure masses as its scenes' counts."""
    return replace(data, counts=masses(x, p))


def log_posterior(data: TrainingSet, x: Exposure, p: PairParams, config: EMConfig) -> float:
    """The objective the refit climbs: the exposure-normalised log-likelihood plus log p(θ)."""
    return e_step(rated(data, x, p), p)[1] + log_prior(data, p, config.prior)


_NAMES = ("mu", "kappa", "g", "s2")
_LOG = frozenset({"kappa", "s2", "alpha", "beta"})


def _names(a: int) -> tuple[str, ...]:
    return (*_NAMES, "alpha", "beta") if HUMAN_PAIR[a] else _NAMES


def _pack(p: PairParams, a: int) -> FloatArray:
    return np.array(
        [math.log(getattr(p, n)[a]) if n in _LOG else getattr(p, n)[a] for n in _names(a)]
    )


def _unpack(v: FloatArray, p: PairParams, a: int) -> PairParams:
    changes = {}
    for n, value in zip(_names(a), v, strict=True):
        arr = getattr(p, n).copy()
        arr[a] = math.exp(value) if n in _LOG else value
        changes[n] = arr
    return p.replace(**changes)


def _bounds(a: int, config: EMConfig) -> list[tuple[float, float]]:
    box = {
        "mu": (-4 * math.pi, 4 * math.pi),
        "kappa": LOG_KAPPA_RANGE,
        "g": G_RANGE_M,
        "s2": (math.log(config.variance_floor), math.log(S2_MAX_M2)),
        "alpha": LOG_SHAPE_RANGE,
        "beta": LOG_SHAPE_RANGE,
    }
    return [box[n] for n in _names(a)]


def _log_psi_one(
    r: FloatArray, hbar: FloatArray, x: FloatArray, p: PairParams, a: int
) -> FloatArray:
    """log Ψ_a (Q,) of rows with features ``r``, ``hbar`` (Q,) and ``x`` (Q, 2), all of pair a,
    as :func:`~planit.manipulation.densities.log_psi` has it. One pair's parameters are
    scalars, so log I₀(κ) and the Beta's normaliser are taken once, not once per row."""
    mu, kappa, g, s2 = float(p.mu[a]), float(p.kappa[a]), float(p.g[a]), float(p.s2[a])
    along = math.cos(mu) * x[:, 0] + math.sin(mu) * x[:, 1]
    log_i0 = math.log(float(i0e(kappa))) + kappa
    value = kappa * along - 0.5 * (r - g) ** 2 / s2
    value -= 1.5 * LOG_2PI + log_i0 + 0.5 * math.log(s2)
    if p.volume:
        value -= log_shell(r)
    if HUMAN_PAIR[a]:
        alpha, beta = float(p.alpha[a]), float(p.beta[a])
        value += (alpha - 1.0) * np.log(hbar) + (beta - 1.0) * np.log1p(-hbar)
        value -= float(betaln(alpha, beta))
    return np.asarray(value, dtype=float)


def _log_psi_gradient(
    r: FloatArray, hbar: FloatArray, x: FloatArray, p: PairParams, a: int
) -> FloatArray:
    """d log Ψ_a / d(pair a's packed parameters) of the rows of :func:`_log_psi_one`, (Q, n)
    in :func:`_names` order (κ, σ², alpha, β by their logs)."""
    mu, kappa, g, s2 = float(p.mu[a]), float(p.kappa[a]), float(p.g[a]), float(p.s2[a])
    c, s = math.cos(mu), math.sin(mu)
    d = r - g
    columns = [
        kappa * (c * x[:, 1] - s * x[:, 0]),
        kappa * (c * x[:, 0] + s * x[:, 1] - bessel_ratio(kappa)),
        d / s2,
        0.5 * (d * d / s2 - 1.0),
    ]
    if HUMAN_PAIR[a]:
        alpha, beta = float(p.alpha[a]), float(p.beta[a])
        both = float(digamma(alpha + beta))
        columns.append(alpha * (np.log(hbar) - float(digamma(alpha)) + both))
        columns.append(beta * (np.log1p(-hbar) - float(digamma(beta)) + both))
    return np.stack(columns, axis=1)


def _pair_q_gradient(stats_a: FloatArray, p: PairParams, a: int) -> FloatArray:
    """d pair_q(stats_a) / d(packed parameters of pair a), (n,): the statistics' form of
    :func:`_log_psi_gradient` summed over rows."""
    mu, kappa, g, s2 = float(p.mu[a]), float(p.kappa[a]), float(p.g[a]), float(p.s2[a])
    c, s = math.cos(mu), math.sin(mu)
    n = stats_a[ONE]
    squares = stats_a[R2] - 2.0 * g * stats_a[R1] + n * g * g
    out = [
        kappa * (c * stats_a[X1] - s * stats_a[X0]),
        kappa * (c * stats_a[X0] + s * stats_a[X1] - n * bessel_ratio(kappa)),
        (stats_a[R1] - n * g) / s2,
        0.5 * (squares / s2 - n),
    ]
    if HUMAN_PAIR[a]:
        alpha, beta = float(p.alpha[a]), float(p.beta[a])
        both = float(digamma(alpha + beta))
        out.append(alpha * (stats_a[LOGH] - n * (float(digamma(alpha)) - both)))
        out.append(beta * (stats_a[LOG1H] - n * (float(digamma(beta)) - both)))
    return np.asarray(out, dtype=float)


def pair_objective(
    x: Exposure,
    a: int,
    v: FloatArray,
    base: PairParams,
    stats_a: FloatArray,
    rest: FloatArray,
    scene_weight: FloatArray,
    *,
    gradient: bool = True,
) -> tuple[float, FloatArray]:
    """Pair a's part of the expected log posterior at packed parameters ``v`` (n,), and its
    gradient (n,) (an empty array with ``gradient`` False).

    Q_a = pair_q(stats_a) - Σ_s W_s log(rest_s + η_a Σ_{i∈s, pair a} Z_i), with ``stats_a``
    (9,) the responsibilities' statistics plus the prior's pseudo-waypoints, ``rest`` (S,)
    every other pair's part of each scene's normaliser and ``scene_weight`` (S,) W_s, each
    scene's bad waypoints' weight (scenes with none do not count). Both terms' gradients
    are closed forms; dZ_i/dθ is the weighted mean of Ψ_i d log Ψ_i over the exposure, so
    the gradient takes the same one pass over the exposure as the value.
    """
    trial = _unpack(v, base, a)
    q = pair_q(stats_a, trial, a)
    rows = x.pair_rows[a]
    used = scene_weight > 0
    r, hbar, xs = x.r[rows], x.hbar[rows], x.x[rows]
    runs, scenes = x.runs[a], x.run_scene[a]
    eta_a = float(base.eta[a])
    z = np.zeros(0)
    if len(r):
        log_sums, scaled, sums = log_sum_by_runs(
            _log_psi_one(r, hbar, xs, trial, a), x.weight[rows], runs
        )
        z = np.exp(log_sums - x.log_scene_weight[scenes])
    normaliser = rest + eta_a * np.bincount(scenes, weights=z, minlength=x.n_scenes)
    if not np.all(normaliser[used] > 0):
        # A scene with bad waypoints has no mass left (every Z underflowed): θ is far from
        # where the labels lie. Q would be +inf there (log 0); -inf instead makes L-BFGS-B
        # end its search at its last finite point, which m_step's check then weighs
        # against the old parameters.
        return -math.inf, np.zeros(len(v) if gradient else 0)
    value = q - float(scene_weight[used] @ np.log(normaliser[used]))
    if not gradient:
        return value, np.zeros(0)
    out = _pair_q_gradient(stats_a, trial, a)
    if len(r):
        # scene_weight is 0 where a scene is not used, so its normaliser (maybe 0) is not read.
        coefficient = scene_weight * eta_a / np.where(used, normaliser, 1.0)
        per_instance = coefficient[scenes] * z / sums
        row_weight = scaled * np.repeat(per_instance, np.diff(np.r_[runs, len(r)]))
        out -= row_weight @ _log_psi_gradient(r, hbar, xs, trial, a)
    return value, out


def m_step(
    data: TrainingSet,
    x: Exposure,
    resp: FloatArray,
    old: PairParams,
    config: EMConfig,
    *,
    differenced: bool = False,
) -> tuple[PairParams, int]:
    """New parameters from the responsibilities ``resp`` (R,), and how many updates were
    refused. ``differenced`` has L-BFGS-B difference the objective instead of taking its
    gradient (what the refit did before it had one; ``benchmarks/bench_manipulation_refit.py``
    times the two)."""
    refused = 0

    def accept(q_new: float, q_old: float) -> bool:
        nonlocal refused
        if q_new >= q_old - Q_RTOL * max(1.0, abs(q_old)):
            return True
        refused += 1
        return False

    data_stats = statistics(data, resp)
    stats = data_stats + pseudo_statistics(config.prior)
    scene_weight = np.bincount(
        data.scene,
        weights=np.add.reduceat(resp if data.weight is None else resp * data.weight, data.starts),
        minlength=x.n_scenes,
    ).astype(float)
    new = old.copy()
    mass = masses(x, new)
    for a in range(N_PAIRS):
        if data_stats[a, ONE] < MIN_PAIR_WEIGHT:
            continue
        rest = mass @ new.eta - new.eta[a] * mass[:, a]

        def negative(
            v: FloatArray, a: int = a, rest: FloatArray = rest, base: PairParams = new
        ) -> tuple[float, FloatArray]:
            value, gradient = pair_objective(x, a, v, base, stats[a], rest, scene_weight)
            return -value, -gradient

        start = _pack(new, a)
        if differenced:

            def value_only(
                v: FloatArray, a: int = a, rest: FloatArray = rest, base: PairParams = new
            ) -> float:
                args = (x, a, v, base, stats[a], rest, scene_weight)
                return -pair_objective(*args, gradient=False)[0]

            found = minimize(value_only, start, method="L-BFGS-B", bounds=_bounds(a, config))
        else:
            found = minimize(
                negative, start, jac=True, method="L-BFGS-B", bounds=_bounds(a, config)
            )
        if accept(-float(found.fun), -negative(start)[0]):
            new = _unpack(np.asarray(found.x), new, a)
            mass[:, a] = _pair_masses(x, a, new)
    new = new.replace(mu=np.angle(np.exp(1j * new.mu)))
    steps = replace(config, eta_steps=max(config.eta_steps, ETA_STEPS), safeguard=True)
    eta = update_eta(replace(data, counts=mass), data_stats, new.eta, steps, resp)
    refused += int(eta is new.eta)
    return new.replace(eta=np.asarray(eta, dtype=float).copy()), refused


def fit(
    data: TrainingSet,
    x: Exposure,
    init: PairParams,
    config: EMConfig | None = None,
    *,
    differenced: bool = False,
) -> FitResult:
    """The exposure-normalised EM from ``init`` (e.g. the note's fit of the same waypoints);
    ``config``'s prior, floors and cap apply, its tolerance or :data:`EXPOSURE_TOL`, whichever
    is larger. :class:`ConvergenceWarning` when the cap stops it. ``differenced``: as
    :func:`m_step`'s."""
    config = config or EMConfig()
    if data.log_background is not None:
        raise ValueError("the exposure-normalised EM takes no background component")
    tol = max(config.tol, EXPOSURE_TOL)
    began = time.perf_counter()
    params = init.copy()
    trace = [log_posterior(data, x, params, config) / data.n_waypoints]
    refused, converged, n_iter = 0, False, 0
    resp = e_step(rated(data, x, params), params)[0]
    with threadpool_limits(REFIT_BLAS_THREADS, user_api="blas"):
        for n_iter in range(1, config.max_iter + 1):  # noqa: B007 - n_iter is reported
            params, refused_now = m_step(data, x, resp, params, config, differenced=differenced)
            refused += refused_now
            resp, ll = e_step(rated(data, x, params), params)
            trace.append((ll + log_prior(data, params, config.prior)) / data.n_waypoints)
            if abs(trace[-1] - trace[-2]) < tol:
                converged = True
                break
    if not converged:
        warnings.warn(
            f"the exposure-normalised EM did not converge in {config.max_iter} iterations "
            f"(last gain {trace[-1] - trace[-2]:.2e} per waypoint, tol {tol})",
            ConvergenceWarning,
            stacklevel=2,
        )
    return FitResult(
        params=params,
        trace=trace,
        n_iter=n_iter,
        converged=converged,
        n_waypoints=data.n_waypoints,
        n_rows=len(data.r),
        seconds=time.perf_counter() - began,
        refused=refused,
        pair_weight=np.bincount(data.pair, weights=resp, minlength=N_PAIRS).astype(float),
    )
