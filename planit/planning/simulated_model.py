"""A model learned, in memory, from a simulated crowd: for tests and benchmarks of planning.

It is fitted the way the service fits one (:func:`app.services.learning.learn`
with the default settings: MAP-EM with the background and presence
components, prior strength 10), on the bad segments that a simulated
``planit`` crowd (:mod:`planit.crowd_sim`) marks on sampled trajectories of
generated rooms. It is not :data:`planit.affordance.params.REFERENCE_PARAMS`,
the simulator's truth: what it knows of a room it learned from labels.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planit.affordance.em import EMConfig
from planit.affordance.params import AffordanceParams
from planit.affordance.priors import Prior
from planit.dataset import generate_rooms, sample_room
from planit.evaluation.options import relabel
from planit.evaluation.protocol import Labelled, Room, Settings, fit_rooms
from planit.planning.sampler import SamplerConfig
from planit.world.spec import EnvironmentSpec

#: Trajectories sampled per training room (the dataset's 20 would double the time).
TRAJECTORIES_PER_ROOM = 12


def learned_params(
    specs: Sequence[EnvironmentSpec],
    *,
    seed: int = 0,
    n_trajectories: int = TRAJECTORIES_PER_ROOM,
    corridor: bool = False,
) -> AffordanceParams:
    """EM on a simulated crowd's labels of trajectories sampled in ``specs``; ``corridor``
    adds the corridor term (``PLANIT_LEARN_CORRIDOR``, off in the service by default)."""
    config = SamplerConfig(n_trajectories=n_trajectories)
    rooms = []
    for spec in specs:
        records = sample_room(spec, seed, config)
        trajectories = [
            Labelled(r.id, r.environment_id, np.asarray(r.waypoints, dtype=float), [])
            for r in records
        ]
        rooms.append(Room(spec, trajectories))
    labelled = relabel(rooms, spammers=0.0, seed=seed)
    # The service's defaults (app/settings.py): 3 starts, 200 iterations, prior strength 10,
    # background and presence components.
    em = EMConfig(n_restarts=3, max_iter=200, prior=Prior(10.0))
    settings = Settings(em=em, seed=seed, background=True, presence=True, corridor=corridor)
    return fit_rooms(labelled, settings, seed=seed)


def learned_on_living_rooms(
    n_rooms: int = 8, *, seed: int = 0, corridor: bool = False
) -> AffordanceParams:
    """:func:`learned_params` on the generated living rooms ``living-room-s<seed>-000`` …"""
    specs = [r.spec for r in generate_rooms(0, n_rooms, seed=seed)]
    return learned_params(specs, seed=seed, corridor=corridor)
