"""EM over attribute pairs: the E-step against a naive reference, monotone objectives, the
M-step's closed forms, the bookkeeping, and recovery on a small simulated crowd."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

from planit.manipulation.background import (
    BACKGROUNDS,
    log_coverage_density,
    log_uniform_density,
    pose_columns,
    pose_coverage_weights,
    reachable_volume,
)
from planit.manipulation.coverage import coverage_weights, log_kde, pair_columns, scott_bandwidths
from planit.manipulation.em import (
    ConvergenceWarning,
    EMConfig,
    NothingToLearn,
    Prior,
    _run,
    background_responsibility,
    e_step,
    fit,
    fit_from,
    log_posterior,
    m_step,
    segment_poses,
    training_set,
    update_background,
)
from planit.manipulation.generator import generate_scenes
from planit.manipulation.model import Instances, instances_of, log_cost
from planit.manipulation.params import HUMAN_PAIR, N_PAIRS, PAIR_INDEX, PairParams, random_params
from planit.manipulation.pipeline import bad_training_set, fit_study, simulate_study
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


def _naive_instance_terms(
    inst: Instances, pos: np.ndarray, ax: np.ndarray, p: PairParams
) -> list[float]:
    """By plain loops, each instance's prior times its Ψ at the one waypoint ``pos``, ``ax``
    (1, 3): p(z_i | E) Ψ_i(t), normalised over the scene's instances."""
    terms = []
    for i in range(len(inst)):
        one = Instances(
            inst.pair[i : i + 1],
            inst.position[i : i + 1],
            inst.height[i : i + 1],
            inst.owner[i : i + 1],
        )
        psi_i = math.exp(float(log_cost(pos, ax, one, p)[0]))  # a lone instance has prior 1
        terms.append(p.eta[inst.pair[i]] / p.eta[inst.pair].sum() * psi_i)
    return terms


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
        weights = _naive_instance_terms(inst, pos, ax, p)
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


# ---- coverage weights (planit.manipulation.coverage) --------------------------------


def test_log_kde_matches_a_naive_sum_of_gaussians() -> None:
    rng = np.random.default_rng(11)
    sample = rng.normal(size=(700, 3))  # more than one chunk of KDE_CHUNK rows
    points = rng.normal(size=(600, 3))
    bw = np.array([0.3, 0.5, 0.2])
    got = log_kde(points, sample, bw)
    for j in (0, 1, 599):
        kernels = [
            math.prod(
                math.exp(-0.5 * ((points[j, d] - s[d]) / bw[d]) ** 2)
                / (bw[d] * math.sqrt(2 * math.pi))
                for d in range(3)
            )
            for s in sample
        ]
        assert got[j] == pytest.approx(math.log(sum(kernels) / len(sample)), rel=1e-10)


def test_scott_bandwidths_share_one_for_the_direction() -> None:
    rng = np.random.default_rng(12)
    sample = np.column_stack(
        [rng.normal(0, 0.2, 500), rng.normal(0, 1.0, 500), rng.normal(0, 3.0, 500)]
    )
    bw = scott_bandwidths(sample)
    factor = 500 ** (-1 / 6)  # d = 3 columns, an angle in the last two: 2 dimensions
    sd = sample.std(axis=0, ddof=1)
    assert bw[0] == pytest.approx(sd[0] * factor)
    assert bw[1] == bw[2] == pytest.approx(math.sqrt((sd[1] ** 2 + sd[2] ** 2) / 2) * factor)


def test_coverage_weights_match_a_naive_reference() -> None:
    instances, positions, axes, scene_of = _random_data(13, n=200)
    cover = training_set(instances, positions, axes, scene_of)
    bad = training_set(instances, positions[:60], axes[:60], scene_of[:60])
    w = coverage_weights(bad, cover)
    naive = np.empty(len(bad.r))
    for row in range(len(bad.r)):
        a = bad.pair[row]
        ref = np.flatnonzero(cover.pair == a)
        human = bool(HUMAN_PAIR[a])
        sample = pair_columns(cover, ref, human)
        point = pair_columns(bad, np.array([row]), human)
        density = math.exp(float(log_kde(point, sample, scott_bandwidths(sample))[0]))
        naive[row] = 1.0 / (len(ref) * density)
    np.testing.assert_allclose(w, naive / naive.mean(), rtol=1e-8)
    assert w.mean() == pytest.approx(1.0)


def test_coverage_weights_undo_where_the_waypoints_went() -> None:
    # One head; waypoints crowd in close to it (coverage ∝ exp(-r / 0.15)), and the bad ones
    # are kept with probability N(r; 0.35, 0.1²) (unnormalised): the bad rows' plain mean
    # distance is pulled in by the coverage, the weighted one is near 0.35.
    scene = scene_with("knife", laptop=False)
    inst = instances_of(scene)
    head = scene.people[0].head
    rng = np.random.default_rng(14)
    n = 6000
    r = rng.exponential(0.15, n) + 0.05
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    positions = np.asarray(head) + r[:, None] * u
    axes = np.tile([0.0, 0.0, 1.0], (n, 1))
    keep = rng.random(n) < np.exp(-0.5 * ((r - 0.35) / 0.1) ** 2)
    cover = training_set([inst], positions, axes, np.zeros(n, dtype=int))
    bad = training_set([inst], positions[keep], axes[keep], np.zeros(int(keep.sum()), dtype=int))
    head_rows = bad.pair == PAIR_INDEX[(A.sharp, A.human_head)]
    w = coverage_weights(bad, cover)[head_rows]
    r_bad = bad.r[head_rows]
    assert r_bad.mean() < 0.30
    assert np.average(r_bad, weights=w) == pytest.approx(0.35, abs=0.03)


def test_integer_weights_equal_repeated_waypoints() -> None:
    instances, positions, axes, scene_of = _random_data(15, n=120)
    repeats = np.random.default_rng(16).integers(1, 4, len(positions))
    data = training_set(instances, positions, axes, scene_of)
    # The weight of a waypoint's rows: how often it is repeated (rows come scene by scene).
    order = np.concatenate([np.flatnonzero(scene_of == s) for s in np.unique(scene_of)])
    weighted = dataclasses.replace(data, weight=repeats[order][data.waypoint].astype(float))
    idx = np.repeat(np.arange(len(positions)), repeats)
    repeated = training_set(instances, positions[idx], axes[idx], scene_of[idx])
    start = random_params(np.random.default_rng(17), volume=True)
    config = EMConfig(prior=Prior(5.0), safeguard=False)
    a, _ = m_step(weighted, e_step(weighted, start)[0], start, config)
    b, _ = m_step(repeated, e_step(repeated, start)[0], start, config)
    for name in ("g", "s2", "mu", "kappa", "eta"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-9, atol=1e-12)


def test_unit_weights_and_the_switch_off_reproduce_the_plain_fit() -> None:
    rng = np.random.default_rng(18)
    study = simulate_study(rng, n_scenes=6, paths_per_scene=3)
    config = EMConfig(prior=Prior(5.0), n_restarts=2)
    data, off = fit_study(study, range(6), np.random.default_rng(19), config)
    assert data.weight is None
    plain = fit(bad_training_set(study, range(6)), np.random.default_rng(19), config)
    ones = fit(
        dataclasses.replace(data, weight=np.ones(len(data.r))), np.random.default_rng(19), config
    )
    for name in ("g", "s2", "mu", "kappa", "eta"):
        np.testing.assert_array_equal(getattr(off.params, name), getattr(plain.params, name))
        np.testing.assert_allclose(
            getattr(ones.params, name), getattr(plain.params, name), rtol=1e-9
        )
    weighted, on = fit_study(study, range(6), np.random.default_rng(19), config, coverage=True)
    assert weighted.weight is not None
    assert weighted.weight.mean() == pytest.approx(1.0)
    assert not np.allclose(on.params.g, off.params.g)


# ---- the background component (planit.manipulation.background) ----------------------


def test_e_step_with_a_background_matches_a_naive_reference() -> None:
    instances, positions, axes, scene_of = _random_data(20)
    log_b = np.random.default_rng(21).normal(0.0, 1.0, len(positions))
    data = training_set(instances, positions, axes, scene_of, log_b)
    p = random_params(np.random.default_rng(22), volume=True)
    p = p.replace(eta=np.random.default_rng(23).dirichlet(np.ones(N_PAIRS)))
    share = 0.3
    resp, ll = e_step(data, p, share)
    rho = background_responsibility(data, resp)
    order = np.concatenate([np.flatnonzero(scene_of == s) for s in np.unique(scene_of)])
    np.testing.assert_array_equal(data.log_background, log_b[order])
    naive_ll = 0.0
    for w, original in enumerate(order):
        inst = instances[scene_of[original]]
        pos, ax = positions[original : original + 1], axes[original : original + 1]
        weights = [(1 - share) * w for w in _naive_instance_terms(inst, pos, ax, p)]
        background = share * math.exp(log_b[original])
        total = sum(weights) + background
        naive_ll += math.log(total)
        rows = slice(data.starts[w], data.starts[w] + len(inst))
        np.testing.assert_allclose(resp[rows], np.array(weights) / total, rtol=1e-9, atol=1e-15)
        assert rho[w] == pytest.approx(background / total, rel=1e-8, abs=1e-12)
    assert ll == pytest.approx(naive_ll, rel=1e-10)
    # No share: the plain likelihood; a share without the data's background is refused.
    assert e_step(data, p, 0.0)[1] == pytest.approx(
        e_step(training_set(instances, positions, axes, scene_of), p)[1], rel=1e-12
    )
    with pytest.raises(ValueError, match="log_background"):
        e_step(training_set(instances, positions, axes, scene_of), p, share)


@pytest.mark.parametrize(
    ("strength", "volume", "level"), [(0.0, True, -1.25), (5.0, True, -1.25), (5.0, False, 0.0)]
)
def test_the_objective_never_decreases_with_a_background(
    strength: float, volume: bool, level: float
) -> None:
    instances, positions, axes, scene_of = _random_data(24)
    # A background about uniform over the azimuth and some cubic metres, at a level (log
    # density per rad, more with the volume term's density in space) where π₀ ends well
    # inside (0, 1), so the pairs and the background both take part in the climb.
    log_b = np.full(len(positions), level - math.log(2 * math.pi))
    log_b += np.random.default_rng(25).normal(0.0, 0.5, len(positions))
    data = training_set(instances, positions, axes, scene_of, log_b)
    config = EMConfig(prior=Prior(strength), volume=volume, max_iter=40, tol=0.0)
    for seed in range(3):
        start = random_params(np.random.default_rng(seed), volume=volume)
        run = _run(data, start, config, config.background_start)
        assert np.all(np.diff(run.trace) >= -1e-10 * np.abs(run.trace[1:])), run.trace
        assert run.trace[-1] > run.trace[0]
        assert 0.05 < run.background_share < 0.95
        assert run.trace[-1] == pytest.approx(
            log_posterior(data, run.params, config.prior, run.background_share) / data.n_waypoints
        )
        # The pairs' responsibilities and the background's add up to the waypoints (π₀ is the
        # mean of the last but one E-step's, converged by now).
        assert run.pair_weight.sum() == pytest.approx(
            data.n_waypoints * (1 - run.background_share), abs=0.02 * data.n_waypoints
        )


def test_update_background_is_the_exact_maximum() -> None:
    instances, positions, axes, scene_of = _random_data(26, n=120)
    data = training_set(instances, positions, axes, scene_of, np.zeros(len(positions)))
    p = random_params(np.random.default_rng(27), volume=True)
    resp, _ = e_step(data, p, 0.4)
    rho = background_responsibility(data, resp)
    best = update_background(data, resp)

    def q(share: float) -> float:
        return float(rho.sum() * math.log(share) + (1 - rho).sum() * math.log1p(-share))

    assert best == pytest.approx(rho.mean())
    for other in (best * 0.9, min(best * 1.02, 0.999), 0.5, 0.01):
        assert q(best) >= q(other)


def test_a_uniform_background_takes_the_share_of_uniform_noise() -> None:
    # 300 bad waypoints close to the laptop (liquid held), 200 uniform over the workspace box:
    # with the uniform background (its density the box's), π₀ comes out near 0.4 and the
    # laptop's pairs keep the 300; without it, the pairs must explain the noise too.
    scene = scene_with("glass_of_water")
    inst = instances_of(scene)
    rng = np.random.default_rng(28)
    laptop = inst.position[list(inst.owner).index("laptop")]
    lo, hi = (np.asarray(c) for c in scene.workspace)
    near = laptop + rng.normal(0, 0.05, (300, 3)) + [0, 0, 0.1]
    noise = rng.uniform(lo, hi, (200, 3))
    positions = np.vstack([near, noise])
    axes = rng.normal(size=(500, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    log_b = np.full(500, log_uniform_density(scene, lambda _p: True))
    data = training_set([inst], positions, axes, np.zeros(500, dtype=int), log_b)
    result = fit(data, rng, EMConfig(prior=Prior(1.0), volume=True))
    assert result.background_share == pytest.approx(0.4, abs=0.06)
    w = result.pair_weight
    laptop_pairs = w[PAIR_INDEX[(A.liquid, A.electronic)]] + w[PAIR_INDEX[(A.liquid, A.fragile)]]
    assert laptop_pairs == pytest.approx(300, rel=0.1)


def test_reachable_volume_counts_the_cells_the_hook_accepts() -> None:
    scene = scene_with()
    lo, hi = (np.asarray(c) for c in scene.workspace)
    box = float(np.prod(hi - lo))
    everything = reachable_volume(scene, lambda _p: True, cell_m=0.05)
    assert everything == pytest.approx(box, rel=0.08)  # whole cells whose centres are inside
    half = reachable_volume(scene, lambda p: bool(p[0] < 0.0), cell_m=0.05)
    assert half == pytest.approx(everything / 2, rel=0.05)
    assert log_uniform_density(scene, lambda _p: True, cell_m=0.05) == pytest.approx(
        -math.log(everything * 2 * math.pi)
    )
    with pytest.raises(ValueError, match="no reachable cell"):
        reachable_volume(scene, lambda _p: False)


def test_coverage_background_matches_a_naive_kernel_sum() -> None:
    rng = np.random.default_rng(29)
    sample_p = rng.uniform([-0.5, -0.4, 0.8], [0.5, 0.4, 1.5], (300, 3))
    sample_a = rng.normal(size=(300, 3))
    sample_a[0] = [0.0, 0.0, 1.0]  # a vertical axis counts as azimuth 0
    points_p = np.vstack([sample_p[:3], rng.uniform([-0.5, -0.4, 0.8], [0.5, 0.4, 1.5], (3, 3))])
    points_a = np.vstack([sample_a[:3], rng.normal(size=(3, 3))])
    got = log_coverage_density(points_p, points_a, sample_p, sample_a)
    bw = scott_bandwidths(pose_columns(sample_p, sample_a))
    kappa = 1.0 / bw[3] ** 2

    def azimuth(a: np.ndarray) -> float:
        return 0.0 if math.hypot(a[0], a[1]) <= 1e-6 else math.atan2(a[1], a[0])

    for j in range(len(points_p)):
        total = 0.0
        for s in range(len(sample_p)):
            k = math.prod(stats.norm.pdf(points_p[j, d], sample_p[s, d], bw[d]) for d in range(3))
            total += k * stats.vonmises.pdf(azimuth(points_a[j]), kappa, loc=azimuth(sample_a[s]))
        assert got[j] == pytest.approx(math.log(total / len(sample_p)), rel=1e-9)


def test_fit_study_with_a_background() -> None:
    rng = np.random.default_rng(30)
    study = simulate_study(rng, n_scenes=6, paths_per_scene=3)
    config = EMConfig(prior=Prior(5.0), n_restarts=2)
    _, off = fit_study(study, range(6), np.random.default_rng(31), config)
    assert off.background_share == 0.0
    for kind in BACKGROUNDS:
        data, on = fit_study(study, range(6), np.random.default_rng(31), config, background=kind)
        assert data.log_background is not None
        assert np.isfinite(data.log_background).all()
        if kind == "coverage":
            # The documented collapse (docs/manipulation.md): bad waypoints are labelled
            # waypoints, so the coverage is densest where they lie and takes them all.
            assert on.background_share > 0.99
        else:
            assert 0.05 < on.background_share < 0.95
            assert on.pair_weight.sum() > 0.1 * data.n_waypoints
        assert not np.allclose(on.params.g, off.params.g)
    with pytest.raises(ValueError, match="not combined"):
        fit_study(study, range(6), rng, config, coverage=True, background="uniform")


def test_integer_waypoint_weights_with_a_background_equal_repeated_waypoints() -> None:
    instances, positions, axes, scene_of = _random_data(32, n=120)
    log_b = np.random.default_rng(33).normal(-1.0, 0.5, len(positions))
    repeats = np.random.default_rng(34).integers(1, 4, len(positions))
    weighted = training_set(instances, positions, axes, scene_of, log_b, repeats.astype(float))
    assert weighted.weight is not None
    # Every row of a waypoint carries its weight.
    np.testing.assert_array_equal(
        weighted.weight, weighted.weight[weighted.starts][weighted.waypoint]
    )
    idx = np.repeat(np.arange(len(positions)), repeats)
    repeated = training_set(instances, positions[idx], axes[idx], scene_of[idx], log_b[idx])
    start = random_params(np.random.default_rng(35), volume=True)
    config = EMConfig(prior=Prior(5.0), safeguard=False)
    resp_w, _ = e_step(weighted, start, 0.3)
    resp_r, _ = e_step(repeated, start, 0.3)
    a, _ = m_step(weighted, resp_w, start, config)
    b, _ = m_step(repeated, resp_r, start, config)
    for name in ("g", "s2", "mu", "kappa", "eta"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-9, atol=1e-12)
    assert update_background(weighted, resp_w) == pytest.approx(
        update_background(repeated, resp_r), rel=1e-10
    )


def test_pose_coverage_weights_are_one_over_the_count_density() -> None:
    log_cov = np.log([2.0, 4.0, 1.0])
    n = np.array([10.0, 10.0, 20.0])
    w = pose_coverage_weights(log_cov, n)
    naive = 1.0 / (n * np.exp(log_cov))
    np.testing.assert_allclose(w, naive / naive.mean(), rtol=1e-12)
