"""Close-proximity terms as planar densities, VM(x_h) N(r; g, sigma²) / r."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, stats

from planit.affordance.design import design_matrix, natural_params
from planit.affordance.em import EMConfig, fit, training_set
from planit.affordance.features import PLANAR_R_FLOOR_M, Instances, grid_features, pair_features
from planit.affordance.model import log_instance_priors, log_psi, point_log_terms
from planit.affordance.params import (
    AT_A_DISTANCE,
    REFERENCE_PARAMS,
    TYPE_INDEX,
    AffordanceParams,
    params_from_json,
    params_to_json,
)
from planit.affordance.priors import Prior
from planit.affordance.starts import random_params, with_planar
from planit.world.vocabulary import ActivityType

SITTING = TYPE_INDEX[ActivityType.sitting]
REACHING = TYPE_INDEX[ActivityType.reaching]
PLANAR = with_planar(REFERENCE_PARAMS, True)


def _pairs(rng: np.random.Generator, n: int) -> tuple[np.ndarray, Instances]:
    points = rng.uniform(-3, 3, (n, 2))
    k = 6
    human = rng.uniform(-1, 1, (k, 2))
    angle = rng.uniform(-np.pi, np.pi, k)
    target = human + rng.uniform(0.5, 3, k)[:, None] * np.column_stack(
        [np.cos(angle), np.sin(angle)]
    )
    return points, Instances(np.arange(k, dtype=np.int64), human, target, angle)


def test_the_planar_term_is_the_papers_divided_by_r_and_stays_linear() -> None:
    """Against a per-pair reference from scipy: log VM + log N(r) - log r for close-proximity
    pairs, the paper's log Ψ for the others; the design matrix, log_psi and the cost map's
    fast path agree, on points on a person too (r floored)."""
    assert PLANAR.planar
    assert not REFERENCE_PARAMS.planar
    rng = np.random.default_rng(0)
    points, inst = _pairs(rng, 300)
    points = np.vstack([points, inst.human])
    f = grid_features(points, inst)
    ours = log_psi(f, PLANAR)
    paper = log_psi(f, REFERENCE_PARAMS)
    near = ~AT_A_DISTANCE[f.type_index]
    t = f.type_index[near]
    angle = np.arctan2(f.xh[near, 1], f.xh[near, 0])
    reference = (
        stats.vonmises.logpdf(angle, PLANAR.kappa_h[t], loc=PLANAR.mu_h[t])
        + stats.norm.logpdf(f.r[near], PLANAR.g[t], np.sqrt(PLANAR.s2[t]))
        - np.log(np.maximum(f.r[near], PLANAR_R_FLOOR_M))
    )
    assert ours[near] == pytest.approx(reference, rel=1e-9, abs=1e-9)
    assert np.array_equal(ours[~near], paper[~near], equal_nan=True)
    phi, valid = design_matrix(f)
    linear = (phi * natural_params(PLANAR)[f.type_index]).sum(axis=1)
    assert linear[valid] == pytest.approx(ours[valid], rel=1e-10, abs=1e-10)
    fast = point_log_terms(points, inst, PLANAR)
    slow = ours.reshape(len(points), len(inst)) + log_instance_priors(inst.type_index, PLANAR.eta)
    finite = np.isfinite(slow)
    assert np.array_equal(np.isfinite(fast), finite)
    assert fast[finite] == pytest.approx(slow[finite], rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("g", [0.5, 1.0, 2.0])
def test_a_planar_close_proximity_term_has_mass_at_most_one(g: float) -> None:
    """Integrated over the plane the paper's term has mass about g (it grows as g moves out);
    the planar one at most Φ(g/sigma) ≤ 1, whatever g."""
    sigma = 0.3
    cell = 0.01
    xs = np.arange(-5, 5, cell) + cell / 2
    grid = np.stack(np.meshgrid(xs, xs), axis=-1).reshape(-1, 2)
    n = len(grid)
    arrays = {k: np.array(v, dtype=float) for k, v in REFERENCE_PARAMS.__dict__.items()}
    arrays["g"][SITTING], arrays["s2"][SITTING] = g, sigma**2
    paper = AffordanceParams(**arrays)
    f = pair_features(grid, np.zeros((n, 2)), np.tile([0.5, 0.0], (n, 1)), np.zeros(n),
                      np.full(n, SITTING))  # fmt: skip
    mass_paper = float(np.exp(log_psi(f, paper)).sum() * cell**2)
    mass_planar = float(np.exp(log_psi(f, with_planar(paper, True))).sum() * cell**2)
    expected_paper = g * stats.norm.cdf(g / sigma) + sigma * stats.norm.pdf(g / sigma)
    # ∫ N(r) r / max(r, floor) dr over r > 0: Φ(g/sigma) but for the floor inside the person
    expected_planar, _ = integrate.quad(
        lambda r: stats.norm.pdf(r, g, sigma) * r / max(r, PLANAR_R_FLOOR_M),
        0.0,
        g + 10 * sigma,
        points=[PLANAR_R_FLOOR_M],
    )
    assert mass_paper == pytest.approx(expected_paper, rel=0.01)
    assert mass_planar == pytest.approx(expected_planar, rel=0.01)
    assert expected_planar <= stats.norm.cdf(g / sigma)


def _sitter_and_idle_reacher(seed: int) -> tuple[list[tuple[np.ndarray, Instances]], list[float]]:
    """Ten 6 m x 6 m rooms, each with a sitter and a reacher. Bad waypoints: 60 a room
    around the sitter (direction VM(0, 2) from their facing, distance N(0.8 m, 0.15²)) and
    30 uniform over the room (a third: crowd noise); none around the reacher."""
    rng = np.random.default_rng(seed)
    rooms = []
    for _ in range(10):
        people = rng.uniform(-2, 2, (2, 2))
        facing = rng.uniform(-np.pi, np.pi, 2)
        ahead = 0.5 * np.column_stack([np.cos(facing), np.sin(facing)])
        inst = Instances(np.array([SITTING, REACHING]), people, people + ahead, facing)
        angle = facing[0] + rng.vonmises(0.0, 2.0, 60)
        r = rng.normal(0.8, 0.15, 60)
        around = people[0] + r[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
        rooms.append((np.concatenate([around, rng.uniform(-3, 3, (30, 2))]), inst))
    return rooms, [36.0] * len(rooms)


def test_a_close_proximity_term_does_not_spread_over_the_room_to_take_the_noise() -> None:
    """The degenerate optimum of the living rooms (docs/learning.md): with the paper's term,
    a close-proximity type with no labels of its own moves g out to about 2.6 m and takes
    the uniform noise from the background, because its mass grows with g. As a planar
    density it cannot gain that way: the background takes the noise."""
    rooms, areas = _sitter_and_idle_reacher(0)
    data = training_set(rooms, areas=areas)
    config = EMConfig(background=True, n_restarts=2, prior=Prior(10.0))

    def shares(p: AffordanceParams) -> tuple[float, float]:
        total = p.eta[SITTING] + p.eta[REACHING] + p.eta0[0]
        return float(p.eta0[0] / total), float(p.eta[REACHING] / total)

    paper = fit(data, np.random.default_rng(0), config).params
    planar = fit(data, np.random.default_rng(0), EMConfig(**{**config.__dict__,
                 "planar_distance": True})).params  # fmt: skip
    assert not paper.planar
    assert planar.planar
    background, reaching = shares(paper)
    assert paper.g[REACHING] > 2.0  # the paper's form: the reacher's term covers the room
    assert reaching > 0.2
    assert background < 0.15
    background, reaching = shares(planar)
    assert background == pytest.approx(1 / 3, abs=0.05)
    assert reaching < 0.05
    assert planar.g[SITTING] == pytest.approx(0.8, abs=0.05)
    assert paper.g[SITTING] == pytest.approx(0.8, abs=0.05)
    # A warm start from a model of the paper's form is switched over.
    warm = fit(data, np.random.default_rng(0), EMConfig(**{**config.__dict__, "n_restarts": 1,
               "planar_distance": True}), init=paper).params  # fmt: skip
    assert warm.planar


def test_the_switch_round_trips_and_older_documents_read_as_the_paper() -> None:
    doc = params_to_json(PLANAR)
    assert doc["planar_distance"] is True
    assert params_from_json(doc).planar
    old = params_to_json(REFERENCE_PARAMS)
    assert "planar_distance" not in old
    assert not params_from_json(old).planar
    with pytest.raises(ValueError, match="planar_distance"):
        params_from_json({**doc, "planar_distance": "yes"})
    start = random_params(np.random.default_rng(0))
    assert with_planar(with_planar(start, True), False).planar is False
    assert with_planar(start, True).copy().planar
