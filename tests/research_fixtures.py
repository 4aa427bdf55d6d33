"""A database with rooms and a stored model, and the app that serves it, for the research API.

Reads are open by default (``api_reads_open``), so the app needs no key here.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
from fastapi import FastAPI
from sqlalchemy import update

from app.db import SessionFactory, transaction
from app.main import create_app
from app.models import Artefact, ModelVersion, Trajectory
from app.services.world import add_environments
from app.settings import Settings
from planit.affordance.params import (
    PRESENCE,
    REFERENCE_PARAMS,
    SCHEMA_VERSION,
    AffordanceParams,
    params_from_json,
    params_to_json,
)
from planit.dataset import EnvironmentRecord
from planit.world.spec import EnvironmentSpec
from tests.world_fixtures import base_spec

#: Rooms the fixtures store: the hand-made room (test-room) under these ids.
ROOM_IDS = ("room-a", "room-b", "room-c", "room-d", "room-e")
BEDROOMS = {"room-b", "room-d"}


def research_app(settings: Settings) -> FastAPI:
    """The real app of ``settings``."""
    return create_app(settings)


def room_spec(room_id: str, category: str = "living_room") -> dict[str, Any]:
    spec = base_spec()
    spec.update(id=room_id, category=category, name=f"Room {room_id}")
    return spec


def l_shaped_spec(room_id: str = "l-room") -> dict[str, Any]:
    """The hand-made room with its top-right corner cut away (cells outside the floor)."""
    spec = copy.deepcopy(room_spec(room_id))
    spec["room"]["outline"] = [[0, 0], [6, 0], [6, 3.2], [4.5, 3.2], [4.5, 5], [0, 5]]
    return spec


def presence_params() -> AffordanceParams:
    """The reference model with the (beyond-the-paper) presence component switched on."""
    arrays = {k: np.array(v, dtype=float) for k, v in REFERENCE_PARAMS.__dict__.items()}
    arrays["mu_h"][PRESENCE] = 0.0
    arrays["kappa_h"][PRESENCE] = 1.0
    arrays["g"][PRESENCE] = 0.5
    arrays["s2"][PRESENCE] = 0.09
    eta = arrays["eta"]
    eta[PRESENCE] = 0.1
    arrays["eta"] = eta / eta.sum()
    return params_from_json(params_to_json(AffordanceParams(**arrays)))


def store_model(factory: SessionFactory, params: AffordanceParams, *, current: bool = True) -> int:
    """Insert a model version of ``params``; its id."""
    with transaction(factory) as session:
        if current:
            session.execute(
                update(ModelVersion).where(ModelVersion.is_current).values(is_current=False)
            )
        version = ModelVersion(
            schema_version=SCHEMA_VERSION,
            parameters=params_to_json(params),
            log_likelihood_trace=[-1.0],
            n_iter=1,
            converged=True,
            n_labels=0,
            n_waypoints=0,
            n_annotators=0,
            last_submission_id=None,
            fit_seconds=0.0,
            is_current=current,
        )
        session.add(version)
        session.flush()
        return version.id


def store_heatmaps(
    factory: SessionFactory, version_id: int, keys: list[str], kind: str = "activity_heatmap"
) -> None:
    with transaction(factory) as session:
        session.add_all(
            Artefact(
                model_version_id=version_id,
                kind=kind,
                key=key,
                path=f"heatmaps/v{version_id}/{kind}-{key}.png",
                media_type="image/png",
                size_bytes=1,
                sha256="0" * 64,
            )
            for key in keys
        )


def seed_rooms(factory: SessionFactory) -> None:
    """The five rooms of :data:`ROOM_IDS`, and two trajectories in room-a."""
    records = [
        EnvironmentRecord(
            id=room_id,
            description=f"The test room as {room_id}",
            spec=EnvironmentSpec.model_validate(
                room_spec(room_id, "bedroom" if room_id in BEDROOMS else "living_room")
            ),
        )
        for room_id in ROOM_IDS
    ]
    with transaction(factory) as session:
        add_environments(session, records)
        session.add_all(
            Trajectory(
                id=f"room-a-t{i}",
                environment_id="room-a",
                waypoints=[[0.5, 0.5, 0.0, 0.0], [1.0, 0.5, 0.0, 1.0]],
                duration_s=1.0,
                length_m=0.5,
                speed_mps=0.5,
                seed=i,
            )
            for i in range(2)
        )
