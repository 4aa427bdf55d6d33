"""True preferences of a simulated crowd: how much each waypoint of a trajectory annoys.

A preference maps a trajectory's waypoints ``[x, y, theta, t]`` (T, 4) in a
room to costs (T,), all >= 0, higher is worse; only their order matters to the
annotators (:mod:`planit.crowd_sim` labels by quantiles). Two, by name:

- ``planit``: the PlanIt mixture cost c(t | E) with the reference parameters,
  the very model family that is fitted; learning on it measures recovery.
- ``proxemic``: hand-written proxemics (:mod:`planit.proxemics`) that the family
  cannot represent exactly; learning on it measures what the model misses.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from planit.affordance.densities import FloatArray
from planit.affordance.features import instances_of
from planit.affordance.model import cost_map
from planit.affordance.params import REFERENCE_PARAMS
from planit.proxemics import proxemic_cost
from planit.world.spec import EnvironmentSpec

Preference = Callable[[FloatArray, EnvironmentSpec], FloatArray]


def planit_cost(waypoints: FloatArray, spec: EnvironmentSpec) -> FloatArray:
    """c(t | E) with :data:`REFERENCE_PARAMS` at waypoints ``[x, y, …]`` (T, >=2); (T,)."""
    points = np.asarray(waypoints, dtype=float)[:, :2]
    return cost_map(points, instances_of(spec), REFERENCE_PARAMS)


PREFERENCES: dict[str, Preference] = {"planit": planit_cost, "proxemic": proxemic_cost}
PREFERENCE_NAMES: tuple[str, ...] = tuple(PREFERENCES)
DEFAULT_PREFERENCE = "planit"


class UnknownPreference(ValueError):
    """A preference name that is not in :data:`PREFERENCES`."""

    def __init__(self, name: str) -> None:
        super().__init__(f"unknown preference {name!r}; known: {', '.join(PREFERENCE_NAMES)}")
        self.name = name


def get_preference(name: str) -> Preference:
    """The preference called ``name``; :class:`UnknownPreference` if there is none."""
    try:
        return PREFERENCES[name]
    except KeyError:
        raise UnknownPreference(name) from None
