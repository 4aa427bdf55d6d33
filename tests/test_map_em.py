"""EM's linear form, its MAP priors and its refusals, against naive references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planit.affordance.design import COLUMNS, design_matrix, natural_params
from planit.affordance.em import (
    EMConfig,
    NothingToLearn,
    e_step,
    fit,
    log_posterior,
    m_step,
    random_params,
    sufficient_statistics,
    training_set,
)
from planit.affordance.features import Instances, PairFeatures, pair_features
from planit.affordance.model import cost_map, log_psi
from planit.affordance.params import AT_A_DISTANCE, REFERENCE_PARAMS, TYPE_INDEX
from planit.affordance.priors import Prior, log_prior
from planit.world.vocabulary import ActivityType


def _rooms(seed: int, n_rooms: int = 10, per_room: int = 50) -> list[tuple[np.ndarray, Instances]]:
    rng = np.random.default_rng(seed)
    rooms = []
    for _ in range(n_rooms):
        k = int(rng.integers(1, 5))
        types = rng.integers(0, len(ActivityType), k)
        human = rng.uniform(-2, 2, (k, 2))
        angle = rng.uniform(-np.pi, np.pi, k)
        dist = np.where(AT_A_DISTANCE[types], rng.uniform(1.5, 3, k), rng.uniform(0.4, 1, k))
        target = human + dist[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        inst = Instances(types.astype(np.int64), human, target, angle)
        rooms.append((rng.uniform(-3, 3, (per_room, 2)), inst))
    return rooms


def _random_pairs(rng: np.random.Generator, n: int) -> PairFeatures:
    """``n`` pairs of random waypoints with random activity instances around them."""
    return pair_features(
        rng.uniform(-3, 3, (n, 2)),
        rng.uniform(-1, 1, (n, 2)),
        rng.uniform(1, 3, (n, 2)),
        rng.uniform(-np.pi, np.pi, n),
        rng.integers(0, len(ActivityType), n),
    )


def test_log_psi_is_linear_in_the_design_matrix() -> None:
    rng = np.random.default_rng(0)
    n = 400
    f = _random_pairs(rng, n)
    phi, valid = design_matrix(f)
    assert phi.shape == (n, len(COLUMNS))
    for p in (REFERENCE_PARAMS, random_params(np.random.default_rng(1))):
        linear = (phi * natural_params(p)[f.type_index]).sum(axis=1)
        direct = log_psi(f, p)
        assert np.all(np.isneginf(direct[~valid]))
        assert linear[valid] == pytest.approx(direct[valid], rel=1e-10, abs=1e-10)


def test_sufficient_statistics_match_a_loop_over_pairs() -> None:
    data = training_set(_rooms(2), weights=[np.full(50, w) for w in np.linspace(0.2, 2, 10)])
    resp, _ = e_step(data, random_params(np.random.default_rng(3)))
    ours = sufficient_statistics(data, resp)
    phi, _ = design_matrix(data.pairs)
    naive = np.zeros_like(ours)
    for i in range(len(resp)):
        naive[data.pairs.type_index[i]] += data.weights[data.waypoint[i]] * resp[i] * phi[i]
    assert ours == pytest.approx(naive, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize(("seed", "background"), [(0, False), (1, False), (2, True), (3, True)])
def test_log_posterior_never_decreases(seed: int, background: bool) -> None:
    rooms = _rooms(seed)
    data = training_set(rooms, areas=[36.0] * len(rooms) if background else None)
    config = EMConfig(prior=Prior(strength=10.0), background=background)
    p = random_params(np.random.default_rng(100 + seed))
    if background:
        p = p.replace(eta=p.eta * 0.9, eta0=np.array([0.1]))
    objective = log_posterior(data, p, config.prior)
    for _ in range(40):
        resp, _ = e_step(data, p)
        p, _ = m_step(data, resp, p, config)
        new = log_posterior(data, p, config.prior)
        assert new >= objective - 1e-9 * abs(objective)
        objective = new
    result = fit(data, np.random.default_rng(seed), EMConfig(n_restarts=1, prior=config.prior,
                 background=background, max_iter=300))  # fmt: skip
    assert np.all(np.diff(result.trace) >= -1e-12)
    assert result.trace[-1] * data.n_waypoints == pytest.approx(
        log_posterior(data, result.params, config.prior), rel=1e-9
    )


def test_the_prior_tames_a_tiny_crowd() -> None:
    """Three aligned waypoints behind a worker: ML gives κ at its cap, MAP a moderate one."""
    working = TYPE_INDEX[ActivityType.working]
    inst = Instances(np.array([working]), np.zeros((1, 2)), np.array([[0.5, 0.0]]), np.zeros(1))
    points = np.array([[-0.6, 0.0], [-0.6001, 0.0], [-0.5999, 0.0]])
    data = training_set([(points, inst)])
    start = REFERENCE_PARAMS
    ml, _ = m_step(data, e_step(data, start)[0], start, EMConfig())
    mapped, _ = m_step(data, e_step(data, start)[0], start, EMConfig(prior=Prior(strength=10.0)))
    assert ml.kappa_h[working] == pytest.approx(500.0)
    assert mapped.kappa_h[working] < 1.0  # R̄ = 3 / (3 + 10)
    assert math.cos(mapped.mu_h[working] - math.pi) == pytest.approx(1.0)  # μ untouched
    assert ml.s2[working] == pytest.approx(0.05**2)  # the floor
    assert 0.1 < mapped.s2[working] < 0.5  # pulled towards the prior's 0.5 m spread
    assert log_prior(mapped, Prior(strength=10.0)) > log_prior(ml, Prior(strength=10.0))


def test_map_agrees_with_ml_on_much_data() -> None:
    rooms = _rooms(4, n_rooms=40, per_room=400)
    data = training_set(rooms)
    start = random_params(np.random.default_rng(5))
    ml = fit(data, np.random.default_rng(6), EMConfig(n_restarts=1), init=start).params
    mapped = fit(
        data, np.random.default_rng(6), EMConfig(n_restarts=1, prior=Prior(10.0)), init=start
    ).params
    grid = np.random.default_rng(7).uniform(-3, 3, (2000, 2))
    for _points, inst in rooms[:10]:
        a, b = cost_map(grid, inst, ml), cost_map(grid, inst, mapped)
        assert np.corrcoef(a, b)[0, 1] > 0.99
    assert mapped.eta == pytest.approx(ml.eta, abs=0.01)


def test_nothing_to_learn_when_no_waypoint_can_be_explained() -> None:
    watching = TYPE_INDEX[ActivityType.watching]
    inst = Instances(np.array([watching]), np.zeros((1, 2)), np.array([[2.0, 0.0]]), np.zeros(1))
    behind = np.array([[-1.0, 0.3], [-0.5, -0.2], [3.0, 0.0]])  # d̄ < 0 or > 1: the Beta is 0
    with pytest.raises(NothingToLearn, match="3 labelled waypoints"):
        training_set([(behind, inst)])
    empty = Instances(np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))
    with pytest.raises(NothingToLearn, match="room with an activity"):
        training_set([(behind, empty)])


def test_presence_is_a_switchable_seventh_component() -> None:
    from planit.affordance.features import instances_of
    from planit.affordance.params import PRESENCE, params_from_json, params_to_json
    from planit.world.spec import EnvironmentSpec
    from tests.world_fixtures import base_spec

    spec = EnvironmentSpec.model_validate(base_spec())
    plain, with_presence = instances_of(spec), instances_of(spec, presence=True)
    assert len(with_presence) == len(plain) + len(spec.humans)
    assert (with_presence.type_index[len(plain) :] == PRESENCE).all()
    # Bad waypoints close around the people, at no activity's edge: presence explains them.
    rng = np.random.default_rng(0)
    around = np.concatenate([h.pose.xy + rng.normal(0.0, 0.5, (150, 2)) for h in spec.humans])
    fit_off = fit(training_set([(around, plain)]), rng, EMConfig(n_restarts=2))
    fit_on = fit(training_set([(around, with_presence)]), rng, EMConfig(n_restarts=2))
    off, on = fit_off.params, fit_on.params
    assert not off.presence
    assert off.eta[PRESENCE] == 0.0
    assert on.presence
    assert np.isfinite(fit_on.log_likelihood)
    assert np.isfinite([on.mu_h[PRESENCE], on.kappa_h[PRESENCE], on.g[PRESENCE]]).all()
    doc = params_to_json(on)
    assert params_from_json(doc).eta[PRESENCE] == pytest.approx(on.eta[PRESENCE])
    assert "presence" not in params_to_json(off)["activities"]
    assert not params_from_json(params_to_json(off)).presence


def test_the_eta_update_is_the_map_optimum_with_unequal_rooms() -> None:
    """With per-room priors and a Dirichlet prior, η lands on the simplex's maximum."""
    from planit.affordance.em import _eta_objective, sufficient_statistics
    from planit.affordance.params import PRESENCE

    rooms = _rooms(7, n_rooms=8, per_room=40)
    data = training_set(rooms)
    config = EMConfig(prior=Prior(strength=30.0), safeguard=False, eta_steps=50)
    p = random_params(np.random.default_rng(8))
    p = p.replace(eta=np.where(np.arange(len(p.eta)) == PRESENCE, 0.0, p.eta))
    p = p.replace(eta=p.eta / p.eta.sum())
    resp, _ = e_step(data, p)
    new, _ = m_step(data, resp, p, config)
    stats = sufficient_statistics(data, resp)
    rows = np.bincount(data.count_row, minlength=len(data.count_rows)).astype(float)

    def objective(eta: np.ndarray) -> float:
        return _eta_objective(data, rows, stats, 0.0, eta, 0.0, config.prior)

    best = objective(new.eta)
    rng = np.random.default_rng(9)
    for _ in range(200):
        step = rng.normal(0.0, 0.01, len(new.eta))
        step[PRESENCE] = 0.0
        trial = np.clip(new.eta * np.exp(step), 1e-9, None)
        trial[PRESENCE] = 0.0
        assert objective(trial / trial.sum()) <= best + 1e-9


def test_a_dropped_last_waypoint_leaves_a_consistent_training_set() -> None:
    walking = TYPE_INDEX[ActivityType.walking]
    inst = Instances(np.array([walking]), np.zeros((1, 2)), np.array([[2.0, 0.0]]), np.zeros(1))
    data = training_set([(np.array([[1.0, 0.2], [3.0, 0.0]]), inst)])  # d̄ = 0.5, then 1.5
    assert data.n_waypoints == 1
    assert data.n_dropped == 1
    assert len(data.pairs) == len(data.waypoint) == len(data.valid) == 1
    resp, ll = e_step(data, REFERENCE_PARAMS)
    assert resp.tolist() == [1.0]
    assert np.isfinite(ll)


def test_the_corridor_term_is_linear_too_and_switchable() -> None:
    from planit.affordance.params import params_from_json, params_to_json

    rng = np.random.default_rng(10)
    n = 300
    f = _random_pairs(rng, n)
    s2_lat = np.where(AT_A_DISTANCE, 0.3, np.nan)
    p = REFERENCE_PARAMS.replace(s2_lat=s2_lat)
    assert p.corridor
    assert not REFERENCE_PARAMS.corridor
    phi, valid = design_matrix(f)
    linear = (phi * natural_params(p)[f.type_index]).sum(axis=1)
    assert linear[valid] == pytest.approx(log_psi(f, p)[valid], rel=1e-10, abs=1e-10)
    assert params_from_json(params_to_json(p)).s2_lat[AT_A_DISTANCE] == pytest.approx(0.3)
    assert not params_from_json(params_to_json(REFERENCE_PARAMS)).corridor
    # Bad waypoints in a strip 0.2 m wide along a walker's line: the fitted corridor is narrow.
    inst = Instances(np.array([TYPE_INDEX[ActivityType.walking]]), np.zeros((1, 2)),
                     np.array([[3.0, 0.0]]), np.zeros(1))  # fmt: skip
    strip = np.column_stack([rng.uniform(0.3, 2.7, 400), rng.normal(0.0, 0.2, 400)])
    data = training_set([(strip, inst)])
    fitted = fit(data, rng, EMConfig(corridor=True, n_restarts=1)).params
    assert fitted.corridor
    assert 0.02 < fitted.s2_lat[TYPE_INDEX[ActivityType.walking]] < 0.08  # about 0.2²
    assert not fit(data, rng, EMConfig(n_restarts=1)).params.corridor
