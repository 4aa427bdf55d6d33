"""Parameters of the attribute-pair model: per pair (held attribute, target attribute) six
numbers, plus the global priors η.

A *pair* is one held-object attribute (what the robot carries: sharp, liquid,
hot) with one target attribute (what it comes near: an object's fragile,
electronic, liquid, hot or soft, a person's head or body). :data:`PAIRS` fixes
their order; every array of :class:`PairParams` has one entry per pair so the
E- and M-steps stay vectorised. Human pairs (target a head or body) have the
Beta height term; for the others ``alpha`` and ``beta`` are unused (NaN).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planit.affordance.densities import FloatArray
from planit.manipulation.spec import HUMAN_ATTRIBUTES, Attribute

#: What a held object can be, as far as carrying it near something goes.
HELD_ATTRIBUTES: tuple[Attribute, ...] = (Attribute.sharp, Attribute.liquid, Attribute.hot)
#: What a target can be: every attribute an object or a person part carries.
TARGET_ATTRIBUTES: tuple[Attribute, ...] = (
    Attribute.fragile,
    Attribute.electronic,
    Attribute.liquid,
    Attribute.hot,
    Attribute.soft,
    Attribute.sharp,
    Attribute.human_head,
    Attribute.human_body,
)
#: The order of the parameter arrays.
PAIRS: tuple[tuple[Attribute, Attribute], ...] = tuple(
    (h, t) for h in HELD_ATTRIBUTES for t in TARGET_ATTRIBUTES
)
N_PAIRS = len(PAIRS)
PAIR_INDEX: dict[tuple[Attribute, Attribute], int] = {p: i for i, p in enumerate(PAIRS)}
#: Whether a pair's target is a person part (the pair has the Beta height term), (P,).
HUMAN_PAIR = np.array([t in HUMAN_ATTRIBUTES for _, t in PAIRS])

IntArray = NDArray[np.int64]


def pair_name(index: int) -> str:
    """``"sharp-human_head"`` for a pair index."""
    held, target = PAIRS[index]
    return f"{held.value}-{target.value}"


@dataclass(frozen=True)
class PairParams:
    """Parameters of every pair, arrays of shape (P,) in :data:`PAIRS` order.

    ``g``, ``s2``: the distance Gaussian's mean (m) and variance (m²).
    ``alpha``, ``beta``: the height Beta of human pairs (NaN for the others).
    ``mu``, ``kappa``: the orientation von Mises, μ an angle (radians) in the
    pair's local frame (:mod:`planit.manipulation.densities`).
    ``eta``: global priors, sum 1; a scene's instance priors are η normalised
    over the scene's instances.
    """

    g: FloatArray
    s2: FloatArray
    alpha: FloatArray
    beta: FloatArray
    mu: FloatArray
    kappa: FloatArray
    eta: FloatArray
    #: Beyond the note (switchable, docs/manipulation.md): Ψ's distance term as a density of
    #: points in space, N(r) / (4π r²), rather than of the distance r.
    volume: bool = False

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "volume":
                continue
            value = np.asarray(getattr(self, f.name), dtype=float)
            if value.shape != (N_PAIRS,):
                raise ValueError(f"{f.name}: shape {value.shape}, expected ({N_PAIRS},)")
            object.__setattr__(self, f.name, value)

    def copy(self) -> PairParams:
        return replace(self, **{name: getattr(self, name).copy() for name in _array_fields()})

    def replace(self, **changes: Any) -> PairParams:
        return replace(self, **changes)


def _array_fields() -> list[str]:
    """The names of the per-pair arrays."""
    return [f.name for f in fields(PairParams) if f.name != "volume"]


def random_params(rng: np.random.Generator, *, volume: bool = False) -> PairParams:
    """A random start: moderate shapes, directions uniform on the half circle, equal priors."""
    nan = np.full(N_PAIRS, np.nan)
    return PairParams(
        g=rng.uniform(0.1, 0.6, N_PAIRS),
        s2=rng.uniform(0.15, 0.4, N_PAIRS) ** 2,
        alpha=np.where(HUMAN_PAIR, rng.uniform(1.0, 3.0, N_PAIRS), nan),
        beta=np.where(HUMAN_PAIR, rng.uniform(1.0, 3.0, N_PAIRS), nan),
        mu=rng.uniform(0.0, np.pi, N_PAIRS),
        kappa=rng.uniform(0.2, 2.0, N_PAIRS),
        eta=np.full(N_PAIRS, 1.0 / N_PAIRS),
        volume=volume,
    )


def params_to_json(p: PairParams) -> dict[str, dict[str, float | None]]:
    """Per pair name its numbers (None for an unused Beta), μ in radians."""
    out: dict[str, dict[str, float | None]] = {}
    for i in range(N_PAIRS):
        out[pair_name(i)] = {
            name: (None if np.isnan(getattr(p, name)[i]) else float(getattr(p, name)[i]))
            for name in _array_fields()
        }
    return out


def params_from_json(doc: dict[str, Any], *, volume: bool) -> PairParams:
    """Parameters from :func:`params_to_json`'s document (``volume`` is not in it);
    ValueError naming the pair or number that is missing or not finite."""
    arrays = {name: np.full(N_PAIRS, np.nan) for name in _array_fields()}
    for i in range(N_PAIRS):
        name = pair_name(i)
        entry = doc.get(name)
        if not isinstance(entry, dict):
            raise ValueError(f"{name}: missing")
        for field_name in _array_fields():
            value = entry.get(field_name)
            optional = field_name in ("alpha", "beta") and not HUMAN_PAIR[i]
            if value is None and optional:
                continue
            if not isinstance(value, int | float) or not np.isfinite(value):
                raise ValueError(f"{name}.{field_name}: expected a finite number, got {value!r}")
            arrays[field_name][i] = float(value)
    return PairParams(**arrays, volume=volume)
