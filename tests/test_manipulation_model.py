"""The attribute-pair model: features, log Ψ against scipy's densities, the scene mixture."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from planit.manipulation.densities import (
    H_MAX_M,
    HBAR_EPS,
    SHELL_FLOOR_M,
    log_psi,
    normalised_height,
    orientation,
    pair_features,
)
from planit.manipulation.model import cost, instances_of, log_cost
from planit.manipulation.params import (
    HUMAN_PAIR,
    N_PAIRS,
    PAIR_INDEX,
    PAIRS,
    PairParams,
    random_params,
)
from planit.manipulation.spec import Attribute, targets
from tests.manipulation_fixtures import scene_with

A = Attribute


def test_normalised_height_follows_the_note() -> None:
    # Below the top: h / h_obj; above: (h_max - h) / h_max; clipped inside (0, 1).
    assert normalised_height(0.6, 1.2) == pytest.approx(0.5)
    assert normalised_height(1.5, 1.2) == pytest.approx((H_MAX_M - 1.5) / H_MAX_M)
    assert normalised_height(0.0, 1.2) == pytest.approx(HBAR_EPS)
    assert normalised_height(H_MAX_M, 1.2) == pytest.approx(HBAR_EPS)


def test_orientation_in_the_horizontal_pair_frame() -> None:
    target = np.array([[1.0, 0.0, 1.0]])
    at = np.zeros((1, 3))
    cases = {
        (1.0, 0.0, 0.0): (1.0, 0.0),  # at the target
        (-1.0, 0.0, 0.0): (-1.0, 0.0),  # away
        (0.0, 1.0, 0.0): (0.0, 1.0),  # across, to the left of the direction
        (1 / math.sqrt(2), 0.0, 1 / math.sqrt(2)): (1.0, 0.0),  # only the floor-plane part counts
        (0.0, 0.0, 1.0): (1.0, 0.0),  # vertical: the documented fallback
    }
    for axis, expected in cases.items():
        x = orientation(at, np.array([axis]), target)
        assert x[0, 0] == pytest.approx(expected, abs=1e-12), axis
    # Rotating the whole configuration about z leaves the frame's coordinates alone.
    c, s = math.cos(0.7), math.sin(0.7)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    axis = np.array([[0.3, 0.8, 0.52]]) / np.linalg.norm([0.3, 0.8, 0.52])
    a = orientation(at, axis, target)
    b = orientation(at @ rot.T, axis @ rot.T, target @ rot.T)
    np.testing.assert_allclose(a, b, atol=1e-12)


def _naive_psi(r: float, hbar: float, x: np.ndarray, a: int, p: PairParams, volume: bool) -> float:
    g, s2, mu, kappa = (float(getattr(p, k)[a]) for k in ("g", "s2", "mu", "kappa"))
    value = stats.norm.pdf(r, g, math.sqrt(s2)) * stats.vonmises.pdf(
        math.atan2(x[1], x[0]), kappa, loc=mu
    )
    if HUMAN_PAIR[a]:
        value *= stats.beta.pdf(hbar, float(p.alpha[a]), float(p.beta[a]))
    if volume:
        value /= 4 * math.pi * max(r, SHELL_FLOOR_M) ** 2
    return float(value)


@pytest.mark.parametrize("volume", [False, True])
def test_log_psi_against_scipy(volume: bool) -> None:
    rng = np.random.default_rng(3)
    p = random_params(rng, volume=volume)
    positions = rng.uniform([-0.5, -0.4, 0.8], [0.5, 0.4, 1.6], (7, 3))
    axes = rng.normal(size=(7, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    points = rng.uniform([-0.5, -0.4, 0.8], [0.9, 0.4, 1.3], (N_PAIRS, 3))
    heights = rng.uniform(0.8, 1.7, N_PAIRS)
    r, hbar, x = pair_features(positions, axes, points, heights)
    pair = np.arange(N_PAIRS)[None, :]
    got = log_psi(r, hbar, x, pair, p)
    for n in range(7):
        for a in range(N_PAIRS):
            want = _naive_psi(r[n, a], hbar[n, a], x[n, a], a, p, volume)
            assert got[n, a] == pytest.approx(math.log(want), rel=1e-9, abs=1e-9)


def test_instances_one_per_held_attribute_and_target() -> None:
    knife = instances_of(scene_with("knife"))
    # The laptop is electronic and fragile; the person has a head and a body.
    assert sorted(PAIRS[i] for i in knife.pair) == sorted(
        [
            (A.sharp, A.electronic),
            (A.sharp, A.fragile),
            (A.sharp, A.human_head),
            (A.sharp, A.human_body),
        ]
    )
    mug = instances_of(scene_with("hot_mug"))
    assert len(mug) == 8
    assert {PAIRS[i][0] for i in mug.pair} == {A.hot, A.liquid}
    head = next(t for t in targets(scene_with()) if t.attribute is A.human_head)
    i = list(knife.pair).index(PAIR_INDEX[(A.sharp, A.human_head)])
    assert tuple(knife.position[i]) == head.position


def test_cost_is_the_prior_weighted_sum_over_the_scene() -> None:
    rng = np.random.default_rng(5)
    p = random_params(rng)
    p = p.replace(eta=rng.uniform(0.1, 1.0, N_PAIRS))
    scene = scene_with("hot_mug")
    inst = instances_of(scene)
    positions = rng.uniform([-0.5, -0.4, 0.8], [0.5, 0.4, 1.5], (5, 3))
    axes = np.tile([[0.0, 1.0, 0.0]], (5, 1))
    got = cost(positions, axes, inst, p)
    weights = p.eta[inst.pair] / p.eta[inst.pair].sum()
    for n in range(5):
        r, hbar, x = pair_features(
            positions[n : n + 1], axes[n : n + 1], inst.position, inst.height
        )
        terms = [
            _naive_psi(r[0, i], hbar[0, i], x[0, i], int(inst.pair[i]), p, False)
            for i in range(len(inst))
        ]
        assert got[n] == pytest.approx(float(weights @ np.array(terms)), rel=1e-9)
    np.testing.assert_allclose(np.log(got), log_cost(positions, axes, inst, p))
