"""The manipulation pairs' exposure-normalised EM (planit.manipulation.exposure): its
likelihood against plain loops, a never-decreasing objective, and the study switch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planit.manipulation import exposure
from planit.manipulation.densities import log_psi
from planit.manipulation.em import (
    ConvergenceWarning,
    EMConfig,
    Prior,
    TrainingSet,
    e_step,
    log_prior,
    pair_q,
    pseudo_statistics,
    statistics,
    training_set,
)
from planit.manipulation.generator import generate_scenes
from planit.manipulation.model import Instances, instances_of, log_cost
from planit.manipulation.params import HUMAN_PAIR, N_PAIRS, PairParams, random_params
from planit.manipulation.pipeline import fit_study, simulate_study


def _poses(
    rng: np.random.Generator, scene_lo: np.ndarray, scene_hi: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray]:
    positions = rng.uniform(scene_lo, scene_hi, (n, 3))
    axes = rng.normal(size=(n, 3))
    return positions, axes / np.linalg.norm(axes, axis=1, keepdims=True)


Data = tuple[
    list[Instances],
    list[tuple[np.ndarray, np.ndarray]],
    list[np.ndarray],
    np.ndarray,
    np.ndarray,
    np.ndarray,
    TrainingSet,
    exposure.Exposure,
]


def _data(seed: int) -> Data:
    rng = np.random.default_rng(seed)
    scenes = generate_scenes(rng, 5)
    instances = [instances_of(s) for s in scenes]
    seen = [_poses(rng, np.array(s.workspace[0]), np.array(s.workspace[1]), 60) for s in scenes]
    weights = [rng.integers(1, 4, 60).astype(float) for _ in scenes]
    # Bad waypoints are labelled ones: some of each scene's seen poses.
    picks = [rng.choice(60, 20, replace=False) for _ in scenes]
    positions = np.concatenate([seen[s][0][picks[s]] for s in range(len(scenes))])
    axes = np.concatenate([seen[s][1][picks[s]] for s in range(len(scenes))])
    scene_of = np.repeat(np.arange(len(scenes)), 20)
    data = training_set(instances, positions, axes, scene_of)
    x = exposure.exposure_of(
        instances, [p for p, _ in seen], [a for _, a in seen], weights, stride=1
    )
    return instances, seen, weights, positions, axes, scene_of, data, x


def _one(inst: Instances, i: int) -> Instances:
    return Instances(
        inst.pair[i : i + 1],
        inst.position[i : i + 1],
        inst.height[i : i + 1],
        inst.owner[i : i + 1],
    )


def _params(seed: int) -> PairParams:
    p = random_params(np.random.default_rng(seed), volume=True)
    return p.replace(eta=np.random.default_rng(seed + 1).dirichlet(np.ones(N_PAIRS)))


def test_the_likelihood_is_the_naive_loops() -> None:
    instances, seen, weights, positions, axes, scene_of, data, x = _data(0)
    p = _params(1)
    naive = 0.0
    for s, inst in enumerate(instances):
        if not len(inst):
            continue
        psi_seen = [np.exp(log_cost(*seen[s], _one(inst, i), p)) for i in range(len(inst))]
        z = [float(weights[s] @ v / weights[s].sum()) for v in psi_seen]
        normaliser = sum(p.eta[inst.pair[i]] * z[i] for i in range(len(inst)))
        for w in np.flatnonzero(scene_of == s):
            pos, ax = positions[w : w + 1], axes[w : w + 1]
            rate = sum(
                p.eta[inst.pair[i]] * math.exp(float(log_cost(pos, ax, _one(inst, i), p)[0]))
                for i in range(len(inst))
            )
            naive += math.log(rate) - math.log(normaliser)
    assert e_step(exposure.rated(data, x, p), p)[1] == pytest.approx(naive, rel=1e-9)


def test_the_objective_never_decreases() -> None:
    _, _, _, _, _, _, data, x = _data(2)
    config = EMConfig(prior=Prior(5.0), volume=True, max_iter=8, tol=0.0)
    with pytest.warns(ConvergenceWarning, match="did not converge in 8"):
        result = exposure.fit(data, x, _params(3), config)
    trace = np.array(result.trace)
    assert len(trace) == 9
    assert np.all(np.diff(trace) >= -1e-9 * np.abs(trace[1:])), trace
    assert trace[-1] > trace[0]
    again = exposure.log_posterior(data, x, result.params, config) / data.n_waypoints
    assert trace[-1] == pytest.approx(again)
    assert log_prior(data, result.params, config.prior) != 0.0


def test_fit_study_refits_on_the_exposure() -> None:
    study = simulate_study(np.random.default_rng(30), n_scenes=6, paths_per_scene=3)
    config = EMConfig(prior=Prior(5.0), n_restarts=2, volume=True)
    _, plain = fit_study(study, range(6), np.random.default_rng(31), config)
    _, refit = fit_study(study, range(6), np.random.default_rng(31), config, exposure=True)
    assert refit.converged
    assert not np.allclose(refit.params.g, plain.params.g)
    with pytest.raises(ValueError, match="neither"):
        fit_study(study, range(6), np.random.default_rng(31), config, exposure=True, coverage=True)


@pytest.mark.parametrize("volume", [True, False])
def test_the_pair_objective_gradient_is_the_differenced_value(volume: bool) -> None:
    _, _, _, _, _, _, data, x = _data(4)
    config = EMConfig(prior=Prior(5.0), volume=volume)
    p = _params(5).replace(volume=volume)
    resp = e_step(exposure.rated(data, x, p), p)[0]
    stats = statistics(data, resp) + pseudo_statistics(config.prior)
    scene_weight = np.bincount(
        data.scene, weights=np.add.reduceat(resp, data.starts), minlength=x.n_scenes
    ).astype(float)
    scene_weight[-1] = 0.0  # as a scene without bad waypoints: its normaliser is not read
    mass = exposure.masses(x, p)
    checked = {True: 0, False: 0}
    for a in np.flatnonzero(np.bincount(data.pair, minlength=N_PAIRS) > 0):
        rows = x.pair_rows[a]
        rowwise = log_psi(x.r[rows], x.hbar[rows], x.x[rows], np.full(rows.stop - rows.start, a), p)
        one_pair = exposure._log_psi_one(x.r[rows], x.hbar[rows], x.x[rows], p, int(a))
        np.testing.assert_allclose(one_pair, rowwise, rtol=1e-12, atol=1e-12)
        rest = mass @ p.eta - p.eta[a] * mass[:, a]
        v = exposure._pack(p, int(a))
        value, gradient = exposure.pair_objective(x, int(a), v, p, stats[a], rest, scene_weight)
        # The value is the M-step's objective: pair a's part of Q at p itself.
        normaliser = mass @ p.eta
        used = scene_weight > 0
        expected = pair_q(stats[a], p, int(a)) - scene_weight[used] @ np.log(normaliser[used])
        assert value == pytest.approx(float(expected), rel=1e-10)
        alone = exposure.pair_objective(
            x, int(a), v, p, stats[a], rest, scene_weight, gradient=False
        )
        assert alone[0] == value
        step = 1e-6
        for k in range(len(v)):
            e = np.zeros(len(v))
            e[k] = step
            up = exposure.pair_objective(x, int(a), v + e, p, stats[a], rest, scene_weight)[0]
            down = exposure.pair_objective(x, int(a), v - e, p, stats[a], rest, scene_weight)[0]
            assert gradient[k] == pytest.approx((up - down) / (2 * step), rel=1e-5, abs=1e-6)
        checked[bool(HUMAN_PAIR[a])] += 1
    assert checked[True], checked
    assert checked[False], checked
