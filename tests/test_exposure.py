"""The exposure-normalised EM (planit.affordance.exposure): its likelihood against a naive loop,
a never-decreasing objective, and what it is for: a band of close passes is not the preference."""

from __future__ import annotations

import numpy as np
import pytest

from planit.affordance import exposure
from planit.affordance.em import ConvergenceWarning, EMConfig, fit
from planit.affordance.features import Instances, grid_features
from planit.affordance.model import log_psi
from planit.affordance.params import (
    TYPE_INDEX,
    AffordanceParams,
    params_from_json,
    params_to_json,
)
from planit.affordance.priors import Prior, log_prior
from planit.affordance.starts import random_params, with_planar
from planit.evaluation.learned import activity_to_background

WORKING = TYPE_INDEX["working"]
WATCHING = TYPE_INDEX["watching"]


def _room(rng: np.random.Generator) -> exposure.ExposureRoom:
    """A worker (always valid pairs) and a watcher with their TV, bad and seen points around."""
    worker = rng.uniform(-1.0, 1.0, 2)
    watcher, tv = rng.uniform(-2.0, 2.0, 2), rng.uniform(-2.0, 2.0, 2)
    instances = Instances(
        np.array([WORKING, WATCHING], dtype=np.int64),
        np.stack([worker, watcher]),
        np.stack([worker + np.array([0.5, 0.0]), tv]),
        np.zeros(2),
    )
    seen = rng.uniform(-3.0, 3.0, (int(rng.integers(50, 120)), 2))
    bad = seen[rng.choice(len(seen), 15, replace=False)] + rng.normal(0.0, 0.05, (15, 2))
    return exposure.ExposureRoom(bad, seen, rng.integers(1, 4, len(seen)).astype(float), instances)


def _params(rng: np.random.Generator, *, planar: bool) -> AffordanceParams:
    p = with_planar(random_params(rng), planar)
    eta = p.eta.copy()
    eta[TYPE_INDEX["presence"]] = 0.0
    eta0 = 0.2
    return p.replace(eta=eta / eta.sum() * (1 - eta0), eta0=np.array([eta0]))


def _naive_log_likelihood(rooms: list[exposure.ExposureRoom], p: AffordanceParams) -> float:
    total = 0.0
    for room in rooms:
        inst = room.instances
        eta = p.eta[inst.type_index]
        psi_seen = np.exp(log_psi(grid_features(room.seen, inst), p)).reshape(-1, len(inst))
        mass = (room.seen_weight[:, None] * psi_seen).sum(0) / room.seen_weight.sum()
        normaliser = float(eta @ mass + p.eta0[0])
        weights = np.ones(len(room.bad)) if room.bad_weight is None else room.bad_weight
        for t, w in zip(room.bad, weights, strict=True):
            psi = np.exp(log_psi(grid_features(t[None], inst), p))
            total += w * (np.log(float(eta @ psi + p.eta0[0])) - np.log(normaliser))
    return total


@pytest.mark.parametrize("planar", [False, True])
def test_the_likelihood_is_the_naive_loops(planar: bool) -> None:
    rng = np.random.default_rng(3)
    rooms = [_room(rng) for _ in range(6)]
    p = _params(rng, planar=planar)
    x = exposure.exposure_set(rooms, stride=1)
    assert exposure.log_likelihood(x, p) == pytest.approx(_naive_log_likelihood(rooms, p), rel=1e-9)
    strided = [
        exposure.ExposureRoom(r.bad, r.seen[::3], r.seen_weight[::3], r.instances) for r in rooms
    ]
    assert exposure.log_likelihood(exposure.exposure_set(rooms, stride=3), p) == pytest.approx(
        _naive_log_likelihood(strided, p), rel=1e-9
    )
    weighted = [
        exposure.ExposureRoom(r.bad, r.seen, r.seen_weight, r.instances, rng.uniform(0, 1, 15))
        for r in rooms
    ]
    assert exposure.log_likelihood(exposure.exposure_set(weighted, stride=1), p) == pytest.approx(
        _naive_log_likelihood(weighted, p), rel=1e-9
    )


@pytest.mark.parametrize("kind", [WORKING, WATCHING])
def test_the_m_steps_gradient_is_the_objectives(kind: int) -> None:
    rng = np.random.default_rng(8)
    rooms = [_room(rng) for _ in range(5)]
    p = _params(rng, planar=True)
    x = exposure.exposure_set(rooms, stride=1)
    stats = rng.uniform(0.5, 2.0, 10)
    rest = rng.uniform(0.1, 1.0, x.n_rooms)
    v = exposure._pack(p, kind)
    _, gradient = exposure.type_objective(x, kind, v, p, stats, rest)
    for k in range(len(v)):
        step = np.zeros(len(v))
        step[k] = 1e-5
        up = exposure.type_objective(x, kind, v + step, p, stats, rest)[0]
        down = exposure.type_objective(x, kind, v - step, p, stats, rest)[0]
        assert gradient[k] == pytest.approx((up - down) / 2e-5, rel=1e-4, abs=1e-6)


def test_the_log_posterior_never_decreases() -> None:
    rng = np.random.default_rng(5)
    rooms = [_room(rng) for _ in range(8)]
    x = exposure.exposure_set(rooms)
    config = EMConfig(max_iter=12, tol=0.0, prior=Prior(10.0), planar_distance=True)
    with pytest.warns(ConvergenceWarning, match="did not converge in 12"):
        # EXPOSURE_TOL still applies: a start this far off needs more than 12 steps.
        result = exposure.fit(x, _params(rng, planar=True), config)
    trace = np.array(result.trace)
    assert len(trace) == 13
    assert (np.diff(trace) >= -1e-9 * np.abs(trace[:-1])).all(), np.diff(trace)
    assert trace[-1] > trace[0]
    final = exposure.log_posterior(x, result.params, config.prior) / x.data.n_waypoints
    assert trace[-1] == pytest.approx(final)
    assert log_prior(result.params, config.prior) != 0.0
    assert result.params.exposure_normalised


def _band_of_passes(rng: np.random.Generator, n_rooms: int) -> list[exposure.ExposureRoom]:
    """Workers at the origin facing +x; the robot seen mostly 0.8-1.0 m away (where the paths
    went); marked bad at a rate proportional to the true Ψ (behind, g 0.5 m, sd 0.3 m)."""
    truth = _truth()
    rooms = []
    for _ in range(n_rooms):
        one = np.array([WORKING], dtype=np.int64)
        instances = Instances(one, np.zeros((1, 2)), np.array([[0.5, 0.0]]), np.zeros(1))
        r = np.concatenate([rng.normal(0.9, 0.08, 3000), rng.uniform(0.4, 2.0, 600)])
        angle = rng.uniform(-np.pi, np.pi, len(r))
        seen = np.stack([r * np.cos(angle), r * np.sin(angle)], axis=1)
        rate = np.exp(log_psi(grid_features(seen, instances), truth))
        bad = seen[rng.random(len(seen)) < rate / rate.max() * 0.3]
        rooms.append(exposure.ExposureRoom(bad, seen, np.ones(len(seen)), instances))
    return rooms


def _truth() -> AffordanceParams:
    p = random_params(np.random.default_rng(0))
    mu, kappa, g, s2 = p.mu_h.copy(), p.kappa_h.copy(), p.g.copy(), p.s2.copy()
    mu[WORKING], kappa[WORKING], g[WORKING], s2[WORKING] = np.pi, 2.0, 0.5, 0.3**2
    return p.replace(mu_h=mu, kappa_h=kappa, g=g, s2=s2)


def test_a_band_of_close_passes_is_not_taken_for_the_preference() -> None:
    rng = np.random.default_rng(11)
    rooms = _band_of_passes(rng, 12)
    x = exposure.exposure_set(rooms, stride=1)  # independent draws, not a path's waypoints
    config = EMConfig(n_restarts=1, max_iter=300)
    mixture = fit(x.data, np.random.default_rng(1), config).params
    exposed = exposure.fit(x, mixture, config).params
    # The paper's mixture learns where the paths went (about 0.9 m); the rates the truth
    # (within the sampling spread: few passes come closer than 0.7 m, seeds give 0.40-0.54).
    assert abs(mixture.g[WORKING] - 0.9) < 0.1
    assert np.sqrt(mixture.s2[WORKING]) < 0.15
    assert abs(exposed.g[WORKING] - 0.5) < 0.15
    assert abs(np.sqrt(exposed.s2[WORKING]) - 0.3) < 0.1
    assert abs(np.angle(np.exp(1j * (exposed.mu_h[WORKING] - np.pi)))) < 0.2
    assert exposed.kappa_h[WORKING] == pytest.approx(2.0, abs=0.5)


def test_the_flag_is_stored_and_read_and_older_documents_are_not_exposure_models() -> None:
    p = _params(np.random.default_rng(2), planar=True).replace(exposure=np.ones(1))
    doc = params_to_json(p)
    assert doc["exposure_normalised"] is True
    assert params_from_json(doc).exposure_normalised
    del doc["exposure_normalised"]
    assert not params_from_json(doc).exposure_normalised
    doc["exposure_normalised"] = "yes"
    with pytest.raises(ValueError, match="exposure_normalised"):
        params_from_json(doc)


def test_the_product_reads_an_exposure_models_background_per_labelled_waypoint() -> None:
    p = _params(np.random.default_rng(2), planar=True)
    inst = _room(np.random.default_rng(4)).instances
    c = np.array([0.1, 1.0])
    per_m2 = activity_to_background(c, inst, p, area=20.0)
    per_waypoint = activity_to_background(c, inst, p.replace(exposure=np.ones(1)), area=20.0)
    np.testing.assert_allclose(per_m2, 20.0 * per_waypoint)


def test_nothing_to_learn_without_bad_waypoints() -> None:
    room = _room(np.random.default_rng(1))
    empty = exposure.ExposureRoom(np.zeros((0, 2)), room.seen, room.seen_weight, room.instances)
    with pytest.raises(exposure.NothingToLearn):
        exposure.exposure_set([empty])
