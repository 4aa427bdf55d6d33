"""The affordance model's numerics against naive references and scipy, and EM's monotonicity."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from planit.affordance.closed_forms import BETA_SHAPE_MAX, beta_from_moments
from planit.affordance.densities import log_beta, log_gaussian, log_vonmises
from planit.affordance.em import (
    EMConfig,
    TrainingSet,
    e_step,
    fit,
    fit_beta_moments,
    fit_gaussian,
    fit_vonmises,
    m_step,
    random_params,
    training_set,
)
from planit.affordance.features import Instances, grid_features, pair_features
from planit.affordance.model import cost_map, log_instance_priors, log_psi, point_log_terms
from planit.affordance.params import (
    AT_A_DISTANCE,
    N_TYPES,
    PRESENCE,
    REFERENCE_PARAMS,
    AffordanceParams,
    params_from_json,
    params_to_json,
)
from planit.world.vocabulary import ActivityType


def _unit(theta: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(theta), np.sin(theta)], axis=1)


# ---- densities -------------------------------------------------------------------


def test_von_mises_matches_scipy() -> None:
    theta = np.linspace(-np.pi, np.pi, 101)
    for mu, kappa in [(0.3, 0.01), (-2.0, 1.5), (1.0, 40.0), (3.0, 700.0)]:
        ours = log_vonmises(_unit(theta), mu, kappa)
        assert np.allclose(ours, stats.vonmises.logpdf(theta, kappa, loc=mu), atol=1e-9)
        assert np.allclose(np.exp(ours), stats.vonmises.pdf(theta, kappa, loc=mu), rtol=1e-9)


def test_beta_and_gaussian_match_scipy() -> None:
    d = np.linspace(0.01, 0.99, 50)
    assert np.allclose(log_beta(d, 1.98, 1.04), stats.beta.logpdf(d, 1.98, 1.04))
    assert np.all(log_beta(np.array([-0.1, 0.0, 1.0, 1.5]), 2.0, 2.0) == -np.inf)
    r = np.linspace(0, 3, 50)
    assert np.allclose(log_gaussian(r, 0.6, 0.09), stats.norm.logpdf(r, 0.6, 0.3))


# ---- M-step pieces ------------------------------------------------------------------


def test_unweighted_von_mises_fit_matches_scipy() -> None:
    rng = np.random.default_rng(0)
    for kappa in (0.7, 3.0, 12.0):
        theta = stats.vonmises.rvs(kappa, loc=1.2, size=4000, random_state=rng)
        x, w = _unit(theta), np.ones(len(theta))
        k_ref, mu_ref, _ = stats.vonmises.fit(theta, fscale=1)
        mu, k_exact = fit_vonmises(x, w, newton_steps=3)
        assert abs(math.remainder(mu - mu_ref, 2 * math.pi)) < 1e-6
        assert k_exact == pytest.approx(k_ref, rel=1e-4)
        _, k_sra = fit_vonmises(x, w)  # the paper's first-order form: close, not exact
        assert k_sra == pytest.approx(k_ref, rel=0.1)


def test_weighted_von_mises_fit_matches_a_direct_computation() -> None:
    rng = np.random.default_rng(1)
    x, w = _unit(rng.uniform(-1, 2, 300)), rng.uniform(0, 1, 300)
    sx = sum(wi * xi[0] for wi, xi in zip(w, x, strict=True))
    sy = sum(wi * xi[1] for wi, xi in zip(w, x, strict=True))
    r_bar = math.hypot(sx, sy) / sum(w)
    mu, kappa = fit_vonmises(x, w)
    assert mu == pytest.approx(math.atan2(sy, sx))
    assert kappa == pytest.approx(r_bar * (2 - r_bar**2) / (1 - r_bar**2))
    assert fit_vonmises(_unit(np.zeros(5)), np.ones(5), kappa_max=500.0)[1] == 500.0


def test_unweighted_beta_fit_matches_scipy_moments() -> None:
    d = stats.beta.rvs(1.98, 1.04, size=5000, random_state=np.random.default_rng(2))
    ours = fit_beta_moments(d, np.ones(len(d)), fallback=1.001)
    theirs = stats.beta.fit(d, method="MM", floc=0, fscale=1)[:2]
    assert ours == pytest.approx(theirs, rel=1e-4)  # scipy solves the moment equations numerically


@pytest.mark.parametrize("d", [0.1, 1 / 3, 0.7, 0.95])
def test_a_beta_without_spread_is_the_fallback_whatever_the_rounding(d: float) -> None:
    # The one-pass variance of one repeated value rounds to about +-1e-16: at 1/3 and 0.7
    # it came out positive and gave shapes of 1e15, at 0.1 negative and the fallback.
    m = d
    v = d * d - m * m + (d * d * 1e-16)  # a few ulps either way
    for rounding in (v, -v, 1e-17, -1e-17):
        assert beta_from_moments(m, rounding, 1.001) == (1.001, 1.001)


def test_a_tight_beta_is_capped_at_the_shape_bound_and_keeps_its_mean() -> None:
    alpha, beta = beta_from_moments(0.7, 1e-6, 1.001)
    assert max(alpha, beta) == pytest.approx(BETA_SHAPE_MAX)
    assert alpha / (alpha + beta) == pytest.approx(0.7)
    loose = beta_from_moments(0.7, 0.01, 1.001)  # alpha 13.98, beta 5.99: left alone
    assert loose == pytest.approx((0.7 * 20.0, 0.3 * 20.0))


def test_weighted_beta_and_gaussian_fits_match_a_direct_computation() -> None:
    rng = np.random.default_rng(3)
    d, w = rng.beta(2, 3, 200), rng.uniform(0, 1, 200)
    m = sum(wi * di for wi, di in zip(w, d, strict=True)) / sum(w)
    v = sum(wi * (di - m) ** 2 for wi, di in zip(w, d, strict=True)) / sum(w)
    alpha, beta = fit_beta_moments(d, w, fallback=1.001)
    assert alpha == pytest.approx(m * (m * (1 - m) / v - 1))
    assert beta == pytest.approx((1 - m) * (m * (1 - m) / v - 1))
    # One repeated value: no spread, no Beta, so the fallback.
    assert fit_beta_moments(np.full(4, 0.3), np.ones(4), fallback=1.001) == (1.001, 1.001)
    r = rng.uniform(0, 2, 200)
    g = sum(wi * ri for wi, ri in zip(w, r, strict=True)) / sum(w)
    s2 = sum(wi * (ri - g) ** 2 for wi, ri in zip(w, r, strict=True)) / sum(w)
    assert fit_gaussian(r, w, variance_floor=0.0025) == pytest.approx((g, s2))
    assert fit_gaussian(np.full(3, 0.7), np.ones(3), variance_floor=0.0025) == pytest.approx(
        (0.7, 0.0025)
    )


# ---- features and the mixture -----------------------------------------------------------


def test_local_frame_matches_a_rotation_by_hand() -> None:
    rng = np.random.default_rng(4)
    n = 50
    human, target = rng.uniform(-3, 3, (n, 2)), rng.uniform(-3, 3, (n, 2))
    points = rng.uniform(-3, 3, (n, 2))
    f = pair_features(points, human, target, np.zeros(n), np.zeros(n, dtype=np.int64))
    for i in range(n):
        axis = math.atan2(*(target[i] - human[i])[::-1])
        rot = np.array([[math.cos(axis), math.sin(axis)], [-math.sin(axis), math.cos(axis)]])
        local_h = rot @ (points[i] - human[i])
        local_o = -(rot @ (points[i] - target[i]))  # axes -e_x, -e_y at the target
        assert f.xh[i] == pytest.approx(local_h / np.linalg.norm(local_h))
        assert f.xo[i] == pytest.approx(local_o / np.linalg.norm(local_o))
        assert f.dbar[i] == pytest.approx(local_h[0] / np.linalg.norm(target[i] - human[i]))
        assert f.r[i] == pytest.approx(np.linalg.norm(points[i] - human[i]))


def test_points_on_the_edge_and_behind() -> None:
    human, target = np.array([[0.0, 0.0]]), np.array([[2.0, 0.0]])
    one = np.zeros(1, dtype=np.int64)

    def at(x: float, y: float) -> tuple[list[float], list[float], float]:
        f = pair_features(np.array([[x, y]]), human, target, np.zeros(1), one)
        return f.xh[0].tolist(), f.xo[0].tolist(), float(f.dbar[0])

    assert at(1.0, 0.0) == ([1.0, 0.0], [1.0, 0.0], 0.5)  # between them: facing both
    assert at(-1.0, 0.0)[0] == [-1.0, 0.0]  # behind the human
    assert at(-1.0, 0.0)[2] == -0.5
    xh, xo, _ = at(1.0, 1.0)  # left of the line: +y for the human, -y for the target
    assert xh[1] > 0
    assert xo[1] < 0


def _naive_log_psi(point: np.ndarray, inst: Instances, i: int, p: AffordanceParams) -> float:
    """log Ψ of one waypoint (2,) with instance ``i`` alone."""
    f = pair_features(
        point[None],
        inst.human[i : i + 1],
        inst.target[i : i + 1],
        inst.facing[i : i + 1],
        inst.type_index[i : i + 1],
    )
    return float(log_psi(f, p)[0])


def _naive_cost(point: np.ndarray, inst: Instances, p: AffordanceParams) -> float:
    total = 0.0
    eta_sum = sum(p.eta[t] for t in inst.type_index)
    for i in range(len(inst)):
        total += p.eta[inst.type_index[i]] / eta_sum * math.exp(_naive_log_psi(point, inst, i, p))
    return total


def _room(rng: np.random.Generator, k: int = 4) -> Instances:
    types = rng.integers(0, len(ActivityType), k)
    human = rng.uniform(-2, 2, (k, 2))
    angle = rng.uniform(-np.pi, np.pi, k)
    dist = np.where(AT_A_DISTANCE[types], rng.uniform(1.5, 3, k), rng.uniform(0.4, 1, k))
    target = human + dist[:, None] * _unit(angle)
    return Instances(types.astype(np.int64), human, target, angle)


def test_cost_map_is_the_mixture() -> None:
    rng = np.random.default_rng(5)
    inst = _room(rng)
    points = rng.uniform(-3, 3, (30, 2))
    ours = cost_map(points, inst, REFERENCE_PARAMS)
    naive = [_naive_cost(p, inst, REFERENCE_PARAMS) for p in points]
    assert ours == pytest.approx(naive, rel=1e-9)
    assert not cost_map(
        points,
        Instances(np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)),
        REFERENCE_PARAMS,
    ).any()


def test_point_log_terms_are_the_pair_features_log_psi() -> None:
    """The cost map's per-instance fast path against the pair-feature reference, with every
    component (presence, the corridor term), a target on its human, and points on people."""
    rng = np.random.default_rng(11)
    arrays = {k: np.array(v, dtype=float) for k, v in REFERENCE_PARAMS.__dict__.items()}
    arrays["mu_h"][PRESENCE], arrays["kappa_h"][PRESENCE] = 0.3, 1.5
    arrays["g"][PRESENCE], arrays["s2"][PRESENCE] = 0.5, 0.09
    arrays["eta"][PRESENCE] = 0.1
    arrays["eta"] /= arrays["eta"].sum() + arrays["eta0"].sum()
    arrays["s2_lat"] = np.where(AT_A_DISTANCE, 0.3, np.nan)
    params = AffordanceParams(**arrays)
    assert params.presence
    assert params.corridor
    inst = _room(rng, 7)
    types = np.append(inst.type_index, [PRESENCE, 1])
    human = np.vstack([inst.human, inst.human[:1], [[0.5, 0.5]]])
    # a presence target ahead of its person, and a watching instance whose target is its human
    target = np.vstack([inst.target, inst.human[:1] + np.array([0.5, 0.0]), [[0.5, 0.5]]])
    inst = Instances(types, human, target, np.append(inst.facing, [0.2, 1.0]))
    points = np.vstack([rng.uniform(-3, 3, (200, 2)), inst.human, inst.target])
    reference = log_psi(grid_features(points, inst), params).reshape(len(points), len(inst))
    reference += log_instance_priors(inst.type_index, params.eta)[None, :]
    ours = point_log_terms(points, inst, params)
    assert np.array_equal(np.isfinite(ours), np.isfinite(reference))
    finite = np.isfinite(reference)
    assert ours[finite] == pytest.approx(reference[finite], rel=1e-12, abs=1e-12)


def _random_training_set(seed: int, n_rooms: int = 12, per_room: int = 60) -> TrainingSet:
    rng = np.random.default_rng(seed)
    rooms = []
    for _ in range(n_rooms):
        inst = _room(rng, int(rng.integers(1, 5)))
        rooms.append((rng.uniform(-3, 3, (per_room, 2)), inst))
    return training_set(rooms)


def test_e_step_matches_a_per_waypoint_computation() -> None:
    rng = np.random.default_rng(6)
    # Rooms of 4, 1 and 3 instances: three blocks, stored out of room order.
    rooms = [(rng.uniform(-3, 3, (20, 2)), _room(rng, k)) for k in (4, 1, 3)]
    data = training_set(rooms)
    assert len(data.blocks) >= 2
    p = random_params(np.random.default_rng(7))
    resp, ll = e_step(data, p)
    naive_ll = 0.0
    for points, inst in rooms:
        for point in points:
            # log c by hand in log space: with random parameters c itself can underflow.
            terms = []
            for i in range(len(inst)):
                share = p.eta[inst.type_index[i]] / p.eta[inst.type_index].sum()
                terms.append(math.log(share) + _naive_log_psi(point, inst, i, p))
            finite = [t for t in terms if t > -math.inf]
            if finite:
                peak = max(finite)
                naive_ll += peak + math.log(sum(math.exp(t - peak) for t in finite))
    assert ll == pytest.approx(naive_ll, rel=1e-9)
    per_waypoint = np.bincount(data.waypoint, weights=resp)
    assert per_waypoint == pytest.approx(np.ones(data.n_waypoints))
    assert data.n_waypoints + data.n_dropped == 60


@pytest.mark.parametrize("seed", range(5))
def test_log_likelihood_never_decreases(seed: int) -> None:
    data = _random_training_set(seed)
    p = random_params(np.random.default_rng(100 + seed))
    resp, ll = e_step(data, p)
    config = EMConfig()
    for _ in range(40):
        p, _ = m_step(data, resp, p, config)
        resp, new_ll = e_step(data, p)
        assert new_ll >= ll - 1e-9 * abs(ll)
        ll = new_ll


def test_eta_update_is_the_share_of_responsibility() -> None:
    data = _random_training_set(8)
    p = random_params(np.random.default_rng(9))
    resp, _ = e_step(data, p)
    new, _ = m_step(data, resp, p, EMConfig(safeguard=False, eta_steps=0))  # the paper's form
    share = np.array([resp[data.pairs.type_index == a].sum() for a in range(N_TYPES)])
    expected = np.maximum(share / data.n_waypoints, 1e-6)
    expected[PRESENCE] = 0.0  # off: these rooms have no presence instances
    assert new.eta == pytest.approx(expected / expected.sum())


def test_fit_reports_its_bookkeeping() -> None:
    data = _random_training_set(10)
    result = fit(data, np.random.default_rng(0), EMConfig(n_restarts=2, max_iter=500))
    assert result.converged
    assert result.n_iter == len(result.trace) - 1
    assert len(result.restart_log_likelihoods) == 2
    assert result.log_likelihood == max(result.restart_log_likelihoods)
    assert np.all(np.diff(result.trace) >= -1e-12)


def test_parameters_round_trip_through_json() -> None:
    doc = json.loads(json.dumps(params_to_json(REFERENCE_PARAMS)))
    back = params_from_json(doc)
    for name in AffordanceParams.__dataclass_fields__:
        assert np.allclose(getattr(back, name), getattr(REFERENCE_PARAMS, name), equal_nan=True)
    assert doc["activities"]["working"]["human"]["mu"] == pytest.approx(
        [-0.9955, -0.0949], abs=1e-3
    )
    with pytest.raises(ValueError, match="schema_version 99"):
        params_from_json({**doc, "schema_version": 99})
    del doc["activities"]["sitting"]["distance"]
    with pytest.raises(ValueError, match="distance"):
        params_from_json(doc)


def test_reference_heatmaps_show_the_papers_shapes() -> None:
    from planit.affordance.heatmaps import activity_heatmap, psi_grid
    from planit.affordance.params import TYPE_INDEX

    def grid(kind: ActivityType) -> np.ndarray:
        return psi_grid(REFERENCE_PARAMS, TYPE_INDEX[kind], n=101)

    def spread(values: np.ndarray) -> int:
        return int((values > values.max() / 2).sum())  # pixels above half the peak

    assert spread(grid(ActivityType.watching)) > 1.5 * spread(grid(ActivityType.interacting))
    working = grid(ActivityType.working)
    assert working[:, :50].sum() > 5 * working[:, 51:].sum()  # behind the worker (x < 0)
    d = np.linspace(0.01, 0.99, 99)
    watching_edge = log_beta(d, REFERENCE_PARAMS.alpha[1], REFERENCE_PARAMS.beta[1])
    assert d[np.argmax(watching_edge)] < 0.2  # highest near the human
    image = activity_heatmap(REFERENCE_PARAMS, TYPE_INDEX[ActivityType.watching])
    assert image.ndim == 3
    assert image.shape[2] == 3


def _noisy_rooms(
    seed: int, noise_share: float
) -> tuple[list[tuple[np.ndarray, Instances]], list[float]]:
    """Waypoints drawn in proportion to the reference cost, plus a share of uniform noise."""
    rng = np.random.default_rng(seed)
    rooms, areas = [], []
    for _ in range(20):
        inst = _room(rng, 3)
        candidates = rng.uniform(-4, 4, (6000, 2))
        c = cost_map(candidates, inst, REFERENCE_PARAMS)
        model_points = candidates[rng.uniform(0, c.max(), len(c)) < c][:200]
        noise = rng.uniform(-4, 4, (int(len(model_points) * noise_share / (1 - noise_share)), 2))
        rooms.append((np.concatenate([model_points, noise]), inst))
        areas.append(64.0)
    return rooms, areas


def test_the_background_component_absorbs_uniform_noise() -> None:
    rooms, areas = _noisy_rooms(11, noise_share=0.3)
    data = training_set(rooms, areas=areas)
    config = EMConfig(background=True, n_restarts=2, max_iter=300)
    result = fit(data, np.random.default_rng(0), config)
    assert result.params.background
    # Less than the 30 % of noise: broad activity terms explain much of it too (at the
    # optimum the exact η steps find; the paper's share update stalls at 0.12 to 0.4).
    assert 0.0 < float(result.params.eta0[0]) < 0.6
    assert np.all(np.diff(result.trace) >= -1e-12)
    doc = params_to_json(result.params)
    assert params_from_json(doc).eta0[0] == pytest.approx(result.params.eta0[0])
    plain = fit(data, np.random.default_rng(0), EMConfig(n_restarts=2, max_iter=300))
    assert not plain.params.background
    assert result.log_likelihood > plain.log_likelihood
    assert "background_eta" not in params_to_json(plain.params)


def test_waypoint_weights_scale_the_fit() -> None:
    rooms, _ = _noisy_rooms(12, noise_share=0.0)
    ones = training_set(rooms)
    twos = training_set(rooms, weights=[np.full(len(p), 2.0) for p, _ in rooms])
    start = random_params(np.random.default_rng(3))
    a, _ = m_step(ones, e_step(ones, start)[0], start, EMConfig())
    b, _ = m_step(twos, e_step(twos, start)[0], start, EMConfig())
    for name in ("mu_h", "kappa_h", "eta", "alpha", "g"):
        assert np.allclose(getattr(a, name), getattr(b, name), equal_nan=True)
    assert e_step(twos, start)[1] == pytest.approx(2 * e_step(ones, start)[1])
    # Random weights: still a monotone (generalised) EM.
    rng = np.random.default_rng(4)
    weighted = training_set(rooms, weights=[rng.uniform(0.1, 1.0, len(p)) for p, _ in rooms])
    result = fit(weighted, np.random.default_rng(5), EMConfig(n_restarts=1, max_iter=300))
    assert np.all(np.diff(result.trace) >= -1e-12)
