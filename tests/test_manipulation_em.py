"""EM over attribute pairs: the E-step against a naive reference, monotone objectives, the
M-step's closed forms, the bookkeeping, and recovery on a small simulated crowd."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planit.manipulation.em import (
    ConvergenceWarning,
    EMConfig,
    NothingToLearn,
    Prior,
    _run,
    e_step,
    fit,
    fit_from,
    log_posterior,
    m_step,
    segment_poses,
    training_set,
)
from planit.manipulation.generator import generate_scenes
from planit.manipulation.model import Instances, instances_of, log_cost
from planit.manipulation.params import N_PAIRS, PAIR_INDEX, random_params
from planit.manipulation.spec import Attribute
from tests.manipulation_fixtures import scene_with, straight_path

A = Attribute


def _random_data(
    seed: int, n: int = 300
) -> tuple[list[Instances], np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    scenes = generate_scenes(rng, 6)
    instances = [instances_of(s) for s in scenes]
    scene_of = rng.integers(0, len(scenes), n)
    lo = np.array([s.workspace[0] for s in scenes])[scene_of]
    hi = np.array([s.workspace[1] for s in scenes])[scene_of]
    positions = rng.uniform(lo, hi)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return instances, positions, axes, scene_of


@pytest.mark.parametrize("volume", [False, True])
def test_e_step_matches_a_naive_reference(volume: bool) -> None:
    instances, positions, axes, scene_of = _random_data(0)
    p = random_params(np.random.default_rng(1), volume=volume)
    p = p.replace(eta=np.random.default_rng(2).dirichlet(np.ones(N_PAIRS)))
    data = training_set(instances, positions, axes, scene_of)
    resp, ll = e_step(data, p)
    # The rows come scene by scene; map each back to its waypoint in the input order.
    order = np.concatenate([np.flatnonzero(scene_of == s) for s in np.unique(scene_of)])
    naive_ll = 0.0
    for w, original in enumerate(order):
        inst = instances[scene_of[original]]
        pos, ax = positions[original : original + 1], axes[original : original + 1]
        # Plain loops: the prior of each instance times its Ψ, normalised over the scene.
        weights = []
        for i in range(len(inst)):
            one = Instances(
                inst.pair[i : i + 1],
                inst.position[i : i + 1],
                inst.height[i : i + 1],
                inst.owner[i : i + 1],
            )
            psi_i = math.exp(float(log_cost(pos, ax, one, p)[0]))  # a lone instance has prior 1
            weights.append(p.eta[inst.pair[i]] / p.eta[inst.pair].sum() * psi_i)
        total = sum(weights)
        naive_ll += math.log(total)
        rows = slice(data.starts[w], data.starts[w] + len(inst))
        np.testing.assert_allclose(resp[rows], np.array(weights) / total, rtol=1e-9, atol=1e-15)
    assert ll == pytest.approx(naive_ll, rel=1e-10)


@pytest.mark.parametrize(
    ("strength", "volume"), [(0.0, False), (5.0, False), (0.0, True), (20.0, True)]
)
def test_the_objective_never_decreases(strength: float, volume: bool) -> None:
    instances, positions, axes, scene_of = _random_data(3)
    data = training_set(instances, positions, axes, scene_of)
    config = EMConfig(prior=Prior(strength), volume=volume, max_iter=40, tol=0.0)
    for seed in range(3):
        start = random_params(np.random.default_rng(seed), volume=volume)
        run = _run(data, start, config)
        assert np.all(np.diff(run.trace) >= -1e-10 * np.abs(run.trace[1:])), run.trace
        assert run.trace[-1] > run.trace[0]
        # The trace is the log posterior per waypoint, computed afresh.
        assert run.trace[-1] == pytest.approx(
            log_posterior(data, run.params, config.prior) / data.n_waypoints
        )


def test_m_step_closed_forms_on_one_pair() -> None:
    # One scene with one instance (a knife and a head, no laptop, the body ignored by weights).
    scene = scene_with("knife", laptop=False)
    inst = instances_of(scene)
    rng = np.random.default_rng(4)
    positions = rng.uniform([-0.4, -0.3, 0.9], [0.5, 0.3, 1.5], (400, 3))
    axes = rng.normal(size=(400, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    data = training_set([inst], positions, axes, np.zeros(400, dtype=int))
    head = PAIR_INDEX[(A.sharp, A.human_head)]
    resp = (data.pair == head).astype(float)  # every waypoint wholly the head's
    config = EMConfig(safeguard=False)
    new, _ = m_step(data, resp, random_params(rng), config)
    r, hbar, x = data.r[resp > 0], data.hbar[resp > 0], data.x[resp > 0]
    assert new.g[head] == pytest.approx(r.mean())
    assert new.s2[head] == pytest.approx(r.var())
    assert new.mu[head] == pytest.approx(math.atan2(x[:, 1].mean(), x[:, 0].mean()))
    r_bar = np.hypot(*x.mean(axis=0))
    assert new.kappa[head] == pytest.approx(r_bar * (2 - r_bar**2) / (1 - r_bar**2))
    m, v = hbar.mean(), hbar.var()
    common = m * (1 - m) / v - 1
    assert (new.alpha[head], new.beta[head]) == pytest.approx((m * common, (1 - m) * common))
    # One scene: η is the share of the responsibilities (the fixed point starts there).
    assert new.eta[head] == pytest.approx(1.0, abs=N_PAIRS * EMConfig().eta_floor)


def test_segment_poses_takes_k_evenly_spaced_waypoints() -> None:
    path = straight_path((0, 0, 1), (1, 0, 1), (1, 0, 0), n=31)
    p, a = segment_poses(path, 0.5, 2.5, k=5)
    times = p[:, 0] * 3.0  # x runs from 0 to 1 over 3 s
    # Waypoints at 0.5 ... 2.4 s (20 of them); five, the first and the last among them.
    np.testing.assert_allclose(times, 0.5 + np.linspace(0, 19, 5).round() / 10)
    assert np.all(a == np.array([1.0, 0.0, 0.0]))
    p, _ = segment_poses(path, 0.0, 0.25)
    assert len(p) == 3


def test_nothing_to_learn() -> None:
    with pytest.raises(NothingToLearn):
        training_set([instances_of(scene_with())], np.zeros((0, 3)), np.zeros((0, 3)), [])


def test_fit_keeps_books_and_warns_when_cut_short() -> None:
    instances, positions, axes, scene_of = _random_data(5, n=150)
    data = training_set(instances, positions, axes, scene_of)
    result = fit(data, np.random.default_rng(0), EMConfig(n_restarts=3, prior=Prior(5.0)))
    assert result.converged
    assert len(result.restart_objectives) == 3
    assert result.objective == max(result.restart_objectives)
    assert result.pair_weight.sum() == pytest.approx(data.n_waypoints)
    assert result.params.eta.sum() == pytest.approx(1.0)
    with pytest.warns(ConvergenceWarning):
        fit(data, np.random.default_rng(0), EMConfig(max_iter=2, tol=0.0, n_restarts=1))


def test_em_learns_a_pair_from_waypoints_drawn_near_its_target() -> None:
    # Bad waypoints around a laptop's top (liquid held) and, fewer, near the head: EM must
    # give the laptop's waypoints to liquid-electronic/fragile and the head's to the person.
    # With the note's distance term a thin shell around the body 1 m out explains the laptop's
    # waypoints as well as the laptop does (docs/manipulation.md); the density in space
    # (volume) spreads such a shell over 4π r² and so tells them apart.
    scene = scene_with("glass_of_water")
    inst = instances_of(scene)
    rng = np.random.default_rng(6)
    laptop = inst.position[list(inst.owner).index("laptop")]
    head = scene.people[0].head
    near_laptop = laptop + rng.normal(0, 0.05, (300, 3)) + [0, 0, 0.1]
    near_head = head + rng.normal(0, 0.05, (100, 3)) - [0.25, 0, 0]
    positions = np.vstack([near_laptop, near_head])
    axes = np.tile([0.0, 0.0, 1.0], (400, 1))
    data = training_set([inst], positions, axes, np.zeros(400, dtype=int))
    result = fit(data, rng, EMConfig(prior=Prior(1.0), volume=True))
    w = result.pair_weight
    laptop_pairs = w[PAIR_INDEX[(A.liquid, A.electronic)]] + w[PAIR_INDEX[(A.liquid, A.fragile)]]
    person_pairs = w[PAIR_INDEX[(A.liquid, A.human_head)]] + w[PAIR_INDEX[(A.liquid, A.human_body)]]
    assert laptop_pairs == pytest.approx(300, rel=0.05)
    assert person_pairs == pytest.approx(100, rel=0.15)


def test_fit_from_starts_where_it_is_told() -> None:
    instances, positions, axes, scene_of = _random_data(5, n=150)
    data = training_set(instances, positions, axes, scene_of)
    config = EMConfig(prior=Prior(5.0), max_iter=20, tol=0.0)
    start = random_params(np.random.default_rng(9), volume=True)
    run = fit_from(data, start, config)
    assert run.trace[0] == pytest.approx(
        log_posterior(data, start, config.prior) / data.n_waypoints
    )
    assert run.trace[-1] >= run.trace[0]
