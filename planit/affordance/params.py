"""The model's parameters: per activity type 4 or 6 numbers, plus the global priors η.

Beyond the paper, a seventh component, ``presence`` (switchable, off unless
the instances include it, :func:`planit.affordance.features.instances_of`):
every person, whatever they do, as a close-proximity term in their own facing
frame, so the model can say that passing close to someone is bad even where no
activity of theirs is crossed (docs/learning.md). Its η is 0 when it is off.

Held as arrays indexed by :data:`TYPES` so the E- and M-steps stay vectorised;
stored as JSON keyed by activity name, with μ as a unit vector like the paper's
parameter files, under a ``schema_version`` so a model stored today can be read
later (:func:`params_from_json` refuses versions it does not know).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any

import numpy as np

from planit.affordance.densities import FloatArray
from planit.world.vocabulary import ActivityType


class Component(StrEnum):
    """What the model has parameters for: the six activities and (beyond) a person's presence."""

    walking = ActivityType.walking.value
    watching = ActivityType.watching.value
    interacting = ActivityType.interacting.value
    sitting = ActivityType.sitting.value
    working = ActivityType.working.value
    reaching = ActivityType.reaching.value
    presence = "presence"

    @property
    def at_a_distance(self) -> bool:
        return self is not Component.presence and ActivityType(self.value).at_a_distance


#: The order of the parameter arrays.
TYPES: tuple[Component, ...] = tuple(Component)
N_TYPES = len(TYPES)
#: Index of a component (or of an :class:`ActivityType`, by its value) in the arrays.
TYPE_INDEX: dict[str, int] = {t.value: i for i, t in enumerate(TYPES)}
PRESENCE = TYPE_INDEX[Component.presence]
#: At-a-distance types have a target-side von Mises and an edge Beta; the others a Gaussian.
AT_A_DISTANCE = np.array([t.at_a_distance for t in TYPES])

SCHEMA_VERSION = 1


@dataclass(frozen=True)
class AffordanceParams:
    """Parameters of every component, arrays of shape (7,) in :data:`TYPES` order.

    Angles ``mu_h``, ``mu_o`` in radians in each activity's local frame. Entries
    that do not apply to a type (``mu_o``, ``kappa_o``, ``alpha``, ``beta`` of a
    close-proximity type; ``g``, ``s2`` of an at-a-distance type) are NaN, and
    so is every entry of ``presence`` when it is off.
    ``eta`` is positive (0 for ``presence`` when it is off); with ``eta0``
    (shape (1,), the prior of the optional uniform background component, 0 when
    it is off) it sums to 1.
    """

    mu_h: FloatArray
    kappa_h: FloatArray
    mu_o: FloatArray
    kappa_o: FloatArray
    alpha: FloatArray
    beta: FloatArray
    g: FloatArray
    s2: FloatArray
    eta: FloatArray
    eta0: FloatArray = field(default_factory=lambda: np.zeros(1))
    #: Beyond the paper: the variance (m²) of the corridor term of an at-a-distance type,
    #: N(lateral offset from the human-target line; 0, s2_lat); NaN where it is off.
    s2_lat: FloatArray = field(default_factory=lambda: np.full(N_TYPES, np.nan))
    #: Beyond the paper: 1 when the close-proximity term is a density of the point in the
    #: plane, VM(x_h) N(r; g, σ²) / r, 0 for the paper's VM(x_h) N(r; g, σ²) (shape (1,);
    #: docs/learning.md, "Close-proximity terms as planar densities").
    distance_jacobian: FloatArray = field(default_factory=lambda: np.zeros(1))
    #: Beyond the paper: 1 when fitted by the exposure-normalised EM
    #: (:mod:`planit.affordance.exposure`), whose η₀ is a rate per labelled waypoint, not per
    #: m² of floor; 0 for the paper's mixture (shape (1,)).
    exposure: FloatArray = field(default_factory=lambda: np.zeros(1))

    @property
    def background(self) -> bool:
        return bool(self.eta0[0] > 0)

    @property
    def presence(self) -> bool:
        """Whether the model has the ``presence`` component."""
        return bool(self.eta[PRESENCE] > 0)

    @property
    def corridor(self) -> bool:
        """Whether the at-a-distance types have the corridor term."""
        return bool(np.isfinite(self.s2_lat[AT_A_DISTANCE]).all())

    @property
    def planar(self) -> bool:
        """Whether the close-proximity terms carry the 1/r Jacobian (planar densities)."""
        return bool(self.distance_jacobian[0] > 0)

    @property
    def exposure_normalised(self) -> bool:
        """Whether the model was fitted as rates over where the robot was seen
        (:mod:`planit.affordance.exposure`)."""
        return bool(self.exposure[0] > 0)

    @property
    def components(self) -> list[int]:
        """Indices of the components in use: the six activities, and presence when on."""
        return [i for i in range(N_TYPES) if i != PRESENCE or self.presence]

    def replace(self, **arrays: FloatArray) -> AffordanceParams:
        return replace(self, **arrays)

    def copy(self) -> AffordanceParams:
        return AffordanceParams(**{k: np.array(v, dtype=float) for k, v in self.__dict__.items()})


def _unit(angle: float) -> list[float]:
    return [float(np.cos(angle)), float(np.sin(angle))]


def _angle(vector: Any, where: str) -> float:
    try:
        x, y = (float(v) for v in vector)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: expected a unit vector [x, y], got {vector!r}") from None
    if not np.isfinite([x, y]).all() or np.hypot(x, y) < 1e-9:
        raise ValueError(f"{where}: {vector!r} is not a direction")
    return float(np.arctan2(y, x))


def params_to_json(p: AffordanceParams) -> dict[str, Any]:
    """A JSON document of ``p`` (schema version :data:`SCHEMA_VERSION`)."""
    activities: dict[str, Any] = {}
    for i in p.components:
        t = TYPES[i]
        entry: dict[str, Any] = {
            "human": {"mu": _unit(p.mu_h[i]), "kappa": float(p.kappa_h[i])},
        }
        if AT_A_DISTANCE[i]:
            entry["target"] = {"mu": _unit(p.mu_o[i]), "kappa": float(p.kappa_o[i])}
            entry["edge"] = {"alpha": float(p.alpha[i]), "beta": float(p.beta[i])}
            if p.corridor:
                entry["corridor"] = {"variance_m2": float(p.s2_lat[i])}
        else:
            entry["distance"] = {"mean_m": float(p.g[i]), "variance_m2": float(p.s2[i])}
        activities[t.value] = entry
    doc: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "activities": activities,
        "eta": {TYPES[i].value: float(p.eta[i]) for i in p.components},
    }
    if p.background:
        doc["background_eta"] = float(p.eta0[0])
    if p.planar:
        doc["planar_distance"] = True
    if p.exposure_normalised:
        doc["exposure_normalised"] = True
    return doc


def params_from_json(doc: dict[str, Any]) -> AffordanceParams:
    """Parameters from :func:`params_to_json`'s document; ValueError naming what is wrong."""
    version = doc.get("schema_version")
    if version != SCHEMA_VERSION:
        raise ValueError(
            f"schema_version {version!r} is not readable by this code (it reads {SCHEMA_VERSION})"
        )
    arrays = {
        k: np.full(N_TYPES, np.nan)
        for k in AffordanceParams.__dataclass_fields__
        if k not in ("eta0", "distance_jacobian", "exposure")
    }
    presence = Component.presence.value in doc.get("activities", {})
    try:
        for i, t in enumerate(TYPES):
            if i == PRESENCE and not presence:
                arrays["eta"][i] = 0.0  # optional (absent: off), so older documents read the same
                continue
            entry = doc["activities"][t.value]
            arrays["mu_h"][i] = _angle(entry["human"]["mu"], f"activities.{t.value}.human.mu")
            arrays["kappa_h"][i] = float(entry["human"]["kappa"])
            if AT_A_DISTANCE[i]:
                where = f"activities.{t.value}.target.mu"
                arrays["mu_o"][i] = _angle(entry["target"]["mu"], where)
                arrays["kappa_o"][i] = float(entry["target"]["kappa"])
                arrays["alpha"][i] = float(entry["edge"]["alpha"])
                arrays["beta"][i] = float(entry["edge"]["beta"])
                if "corridor" in entry:  # optional (absent: off), older documents read the same
                    arrays["s2_lat"][i] = float(entry["corridor"]["variance_m2"])
            else:
                arrays["g"][i] = float(entry["distance"]["mean_m"])
                arrays["s2"][i] = float(entry["distance"]["variance_m2"])
            arrays["eta"][i] = float(doc["eta"][t.value])
    except KeyError as exc:
        raise ValueError(f"parameters lack {exc.args[0]!r}") from None
    eta = arrays["eta"]
    if not (eta[[i for i in range(N_TYPES) if i != PRESENCE or presence]] > 0).all():
        raise ValueError("eta: every prior must be positive")
    # Optional (absent: no background component), so older documents read the same.
    eta0 = float(doc.get("background_eta", 0.0))
    if not 0.0 <= eta0 < 1.0:
        raise ValueError(f"background_eta: {eta0} is not in [0, 1)")
    arrays["eta"] = eta / eta.sum() * (1.0 - eta0)
    flags = {}
    for key in ("planar_distance", "exposure_normalised"):
        # Optional (absent: the paper's form), so older documents read the same.
        flags[key] = doc.get(key, False)
        if not isinstance(flags[key], bool):
            raise ValueError(f"{key}: {flags[key]!r} is not true or false")
    return AffordanceParams(
        **arrays,
        eta0=np.array([eta0]),
        distance_jacobian=np.array([float(flags["planar_distance"])]),
        exposure=np.array([float(flags["exposure_normalised"])]),
    )


def _reference() -> AffordanceParams:
    """The "true" preferences of the crowd simulator (PLANIT_MODEL.md, reference values).

    The note's table comes from a bedroom parameter file. What it leaves out is
    our choice (docs/learning.md): interacting's target side equals its human
    side (the partner is a talker too, and the target frame is the partner's own
    frame) with a symmetric edge Beta(1.5, 1.5); the close-proximity Gaussians
    put the cost just outside a person's reach.
    """
    nan = np.nan
    deg = np.arctan2
    # walking, watching, interacting, sitting, working, reaching; no presence (the paper's)
    mu_h = np.array(
        [
            deg(-0.368, 0.930),
            deg(0.308, 0.951),
            deg(0.074, 0.997),
            deg(0.195, 0.981),
            deg(-0.095, -0.996),
            deg(-0.738, -0.675),
            nan,
        ]
    )
    eta = np.array([1.17, 0.30, 0.17, 0.10, 0.23, 0.21, 0.0])
    return AffordanceParams(
        mu_h=mu_h,
        kappa_h=np.array([2.47, 0.89, 8.20, 4.11, 2.35, 2.40, nan]),
        mu_o=np.array(
            [deg(0.345, 0.938), deg(-0.139, 0.990), deg(0.074, 0.997), nan, nan, nan, nan]
        ),
        kappa_o=np.array([3.31, 3.95, 8.20, nan, nan, nan, nan]),
        # The file's edge coordinate runs from the target (0) to the human (1), its
        # "(target side)"; ours runs from the human, so its alpha and beta swap here.
        alpha=np.array([0.85, 1.04, 1.5, nan, nan, nan, nan]),
        beta=np.array([1.11, 1.98, 1.5, nan, nan, nan, nan]),
        g=np.array([nan, nan, nan, 0.55, 0.6, 0.5, nan]),
        s2=np.array([nan, nan, nan, 0.3**2, 0.3**2, 0.35**2, nan]),
        eta=eta / eta.sum(),
    )


REFERENCE_PARAMS = _reference()
