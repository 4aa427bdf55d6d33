"""Room cost maps of a model version: a bounded sample at learn time, the rest on demand.

A learn draws the cost maps of at most ``learn_publish_rooms`` rooms
(:func:`rooms_to_publish`: the rooms with the most recent learnable labels
first, then the other rooms by id). Every other room's map is drawn the first
time someone asks for it (:func:`ensure_cost_map`, behind
``GET /media/heatmaps/v<id>/cost_map-<room>.png``) and stored like the
published ones: a file under ``heatmaps/v<id>/`` and an ``Artefact`` row of that
version, so the second request is a file. One process draws a given map once
(striped locks make it single-flight); two processes that race both draw the
same picture, each renames its own temporary file into place, and the unique
``(model_version_id, kind, key)`` keeps one row.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import threading
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.db import SessionFactory, transaction
from app.models import Annotator, Artefact, Environment, LabelSubmission, ModelVersion, Trajectory
from app.services import world
from app.services.collation import code_point_order
from app.services.errors import NotFound
from app.settings import Settings
from planit.affordance.params import AffordanceParams, params_from_json
from planit.world.spec import EnvironmentSpec

HEATMAP_DIR = "heatmaps"
COST_MAP_KIND = "cost_map"

#: Locks that make on-demand drawing single-flight per (version, room) in one process;
#: striped, so memory stays bounded however many rooms there are.
_STRIPES = [threading.Lock() for _ in range(64)]


def artefact_path(version_id: int, kind: str, key: str) -> str:
    """Where a version's picture of ``kind`` and ``key`` lives, relative to the media root."""
    return (Path(HEATMAP_DIR) / f"v{version_id}" / f"{kind}-{key}.png").as_posix()


def rooms_to_publish(session: Session, limit: int) -> list[str]:
    """The ids of the rooms a learn draws: at most ``limit``, deterministic.

    Rooms with learnable labels come first, the most recently labelled (highest
    submission id) first; then, if fewer than ``limit`` were labelled, the other
    rooms in id order.
    """
    if limit <= 0:
        return []
    latest = func.max(LabelSubmission.id)
    labelled = list(
        session.execute(
            select(Trajectory.environment_id)
            .join(LabelSubmission, LabelSubmission.trajectory_id == Trajectory.id)
            .join(Annotator, Annotator.id == LabelSubmission.annotator_id)
            .where(
                LabelSubmission.excluded.is_(False),
                Annotator.banned_at.is_(None),
                world.on_navigation(),
            )
            .group_by(Trajectory.environment_id)
            .order_by(latest.desc(), Trajectory.environment_id)
            .limit(limit)
        ).scalars()
    )
    if len(labelled) < limit:
        query = (
            select(Environment.id)
            .where(world.is_navigation())
            .order_by(Environment.id)
            .limit(limit - len(labelled))
        )
        if labelled:
            query = query.where(Environment.id.not_in(labelled))
        labelled += list(session.scalars(query))
    return labelled


def draw_cost_map(
    settings: Settings, version_id: int, params: AffordanceParams, env_id: str, spec_doc: object
) -> Artefact:
    """Draw one room's cost map of the version into the media root (atomically, under a
    temporary name of its own); the row that records it (not added to any session)."""
    from planit.affordance import heatmaps
    from planit.affordance.features import instances_of
    from planit.world.draw import encode_png

    spec = EnvironmentSpec.model_validate(spec_doc)
    image = heatmaps.room_cost_map(spec, instances_of(spec, presence=params.presence), params)
    relative = artefact_path(version_id, COST_MAP_KIND, env_id)
    data = encode_png(image)
    write_atomically(settings.media_root / relative, data)
    return Artefact(
        model_version_id=version_id,
        kind=COST_MAP_KIND,
        key=env_id,
        path=relative,
        media_type="image/png",
        size_bytes=len(data),
        sha256=hashlib.sha256(data).hexdigest(),
    )


def write_atomically(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file no other writer uses."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        tmp.write_bytes(data)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def stored_cost_map(session: Session, version_id: int, env_id: str) -> str | None:
    """The stored cost map's path (relative to the media root), or None."""
    return session.scalar(
        select(Artefact.path).where(
            Artefact.model_version_id == version_id,
            Artefact.kind == COST_MAP_KIND,
            Artefact.key == env_id,
        )
    )


@dataclass(frozen=True)
class _Inputs:
    params: AffordanceParams
    spec_doc: object


def _inputs(session: Session, version_id: int, env_id: str) -> _Inputs:
    version = session.get(ModelVersion, version_id)
    if version is None or version.published_at is None:
        raise NotFound(f"no published model version {version_id}")
    spec_doc = session.scalar(
        select(Environment.spec).where(Environment.id == env_id, world.is_navigation())
    )
    if spec_doc is None:
        raise NotFound(f"no navigation room {env_id!r}")
    return _Inputs(params_from_json(version.parameters), spec_doc)


def ensure_cost_map(
    session_factory: SessionFactory, settings: Settings, version_id: int, env_id: str
) -> str:
    """The room's cost map of the version, drawn and stored now if it never was; its path
    relative to the media root. NotFound if the version was never published or the
    room does not exist. Runs its own short transactions (none while drawing)."""
    with _STRIPES[hash((version_id, env_id)) % len(_STRIPES)]:
        with transaction(session_factory) as session:
            path = stored_cost_map(session, version_id, env_id)
            if path is not None and (settings.media_root / path).is_file():
                return path
            inputs = _inputs(session, version_id, env_id)
        artefact = draw_cost_map(settings, version_id, inputs.params, env_id, inputs.spec_doc)
        try:
            with transaction(session_factory) as session:
                if stored_cost_map(session, version_id, env_id) is None:
                    session.add(artefact)
                    session.flush()
        except IntegrityError:
            pass  # another process stored the same picture first
        return artefact.path


def drawn_rooms(session: Session, version_id: int, limit: int) -> list[str]:
    """The ids of the first ``limit`` rooms whose cost map under the version was drawn, in
    the order they were: the learn's (:func:`rooms_to_publish`, labelled rooms first), then
    those drawn on a first request."""
    return list(
        session.scalars(
            select(Artefact.key)
            .where(Artefact.model_version_id == version_id, Artefact.kind == COST_MAP_KIND)
            .order_by(Artefact.id)
            .limit(limit)
        )
    )


#: (kind, key, path under the media root) of one picture of a model version.
Picture = tuple[str, str, str]


def cost_map_picture(version_id: int, environment_id: str) -> Picture:
    """The room's cost map under the version, drawn or not yet: the path of one not yet
    drawn is where :func:`ensure_cost_map` puts it on its first request."""
    return (
        COST_MAP_KIND,
        environment_id,
        artefact_path(version_id, COST_MAP_KIND, environment_id),
    )


def model_pictures(session: Session, version: ModelVersion) -> list[Picture]:
    """The version's own pictures by kind and key: its activity heatmaps, edge curves and
    manipulation clouds, never a room's cost map (a few dozen at most, whatever the rooms)."""
    return sorted(
        (kind, key, path)
        for kind, key, path in session.execute(
            select(Artefact.kind, Artefact.key, Artefact.path).where(
                Artefact.model_version_id == version.id, Artefact.kind != COST_MAP_KIND
            )
        )
    )


def count_cost_maps(session: Session, version: ModelVersion) -> int:
    """How many room cost maps the version has: one per navigation room once published
    (drawn or not yet), none before."""
    if version.published_at is None:
        return 0
    return int(
        session.scalar(select(func.count()).select_from(Environment).where(world.is_navigation()))
        or 0
    )


def picture_page(
    session: Session,
    version: ModelVersion,
    *,
    limit: int,
    kind: str | None = None,
    after: tuple[str, str] | None = None,
) -> tuple[list[Picture], bool]:
    """Up to ``limit`` of the version's pictures in (kind, key) order, of ``kind`` when
    given, after the (kind, key) ``after``; and whether more follow.

    The version's own pictures (:func:`model_pictures`), and a cost map of every room for
    a published version (:func:`cost_map_picture`). The rooms are read a page at a time,
    so a page costs the same with ten rooms or a hundred thousand.
    """
    own = [
        p
        for p in model_pictures(session, version)
        if (kind is None or p[0] == kind) and (after is None or p[:2] > after)
    ]
    rooms: list[Picture] = []
    wants_rooms = kind in (None, COST_MAP_KIND) and version.published_at is not None
    if wants_rooms and (after is None or after[0] <= COST_MAP_KIND):
        room_order = code_point_order(session, Environment.id)  # Python's, as the merge
        query = select(Environment.id).where(world.is_navigation()).order_by(room_order)
        if after is not None and after[0] == COST_MAP_KIND:
            query = query.where(room_order > after[1])
        rooms = [
            cost_map_picture(version.id, env_id)
            for env_id in session.scalars(query.limit(limit + 1))
        ]
    merged = sorted(own + rooms)
    return merged[:limit], len(merged) > limit


def gallery(session: Session, version: ModelVersion, limit: int) -> list[Picture]:
    """At most ``limit`` of the version's room cost maps to show people: those drawn first
    (:func:`drawn_rooms`, in the order they were), then other rooms in id order."""
    if version.published_at is None or limit <= 0:
        return []
    first = drawn_rooms(session, version.id, limit)
    others, _ = picture_page(session, version, limit=limit + len(first), kind=COST_MAP_KIND)
    drawn = set(first)
    keys = (first + [key for _, key, _ in others if key not in drawn])[:limit]
    return [cost_map_picture(version.id, key) for key in keys]
