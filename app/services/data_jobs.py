"""The data work that ``planit envs/trajectories/data`` and the admin's data page start.

Generating rooms, sampling trajectories, importing and exporting datasets, each
as a function of a session factory (long work opens its own short transactions,
as :func:`app.services.learning.learn` does) with an optional ``progress(done,
total)`` callback. The CLI calls them directly; the worker's handlers
(``worker/handlers.py``) call them for the jobs the data page queues.

Folders typed on the data page are untrusted: :func:`dataset_folder` confines
them to ``PLANIT_DATASETS_DIR``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from sqlalchemy import func, select
from sqlalchemy.orm import InstrumentedAttribute, Session

from app.db import SessionFactory, transaction
from app.models import Environment, LabelSubmission, Trajectory
from app.services import datasets, world
from app.services.errors import Invalid
from app.settings import Settings
from planit.dataset import (
    EnvironmentRecord,
    environment_ids,
    read_dataset,
    sample_room,
)
from planit.dataset import generate_rooms as generate_room_records
from planit.planning.sampler import SamplerConfig

#: ``progress(done, total)``: called after each step.
Progress = Callable[[int, int], object]

#: Longest folder name the data page accepts, characters.
MAX_FOLDER_CHARS = 255


def _no_progress(_done: int, _total: int) -> None:
    return None


@dataclass(frozen=True)
class Generated:
    """What :func:`generate_rooms` did: the rooms stored, and those already there."""

    stored: list[EnvironmentRecord]
    already_there: list[str] = field(default_factory=list)


def generate_rooms(
    factory: SessionFactory,
    bedrooms: int,
    living_rooms: int,
    seed: int,
    *,
    free_standing_seat: float = 0.0,
    progress: Progress = _no_progress,
    skip_existing: bool = False,
) -> Generated:
    """Generate rooms with people busy in them and store them in one transaction.

    Generation runs outside any transaction. Rooms whose id is already stored
    make it raise :class:`app.services.world.AlreadyExists` before anything is
    generated or written, unless ``skip_existing``: then only the new ones are
    generated and stored, so a job run again after it had stored its rooms stores
    nothing.
    """
    planned = environment_ids(bedrooms, living_rooms, seed)
    with transaction(factory) as session:
        existing = world.existing_environment_ids(session, planned)
    if existing and not skip_existing:
        raise world.already_exist(existing)
    total = len(planned) - len(existing)
    done = 0

    def step(_room: EnvironmentRecord) -> None:
        nonlocal done
        done += 1
        progress(done, total)

    progress(0, total)
    rooms = generate_room_records(
        bedrooms,
        living_rooms,
        seed,
        progress=step,
        free_standing_seat=free_standing_seat,
        skip_ids=existing,
    )
    with transaction(factory) as session:
        world.add_environments(session, rooms)  # refuses rooms stored meanwhile, too
    return Generated(stored=rooms, already_there=sorted(existing))


@dataclass(frozen=True)
class Sampled:
    """What :func:`sample_trajectories` did."""

    rooms: int
    trajectories: int
    short: list[str] = field(default_factory=list)  # "room (n)" of rooms that gave fewer


def sample_trajectories(
    factory: SessionFactory,
    per_env: int,
    seed: int,
    *,
    speed_mps: float = 0.5,
    progress: Progress = _no_progress,
) -> Sampled:
    """Sample ``per_env`` diverse trajectories for every room that has none yet.

    One room per transaction, so the work done is kept if it stops midway, and
    a run again picks up the rooms still without trajectories.
    """
    config = SamplerConfig(n_trajectories=per_env, speed_mps=speed_mps)
    with transaction(factory) as session:
        pending = [
            world.environment_spec(e) for e in world.environments_without_trajectories(session)
        ]
    total = 0
    short: list[str] = []
    if pending:
        progress(0, len(pending))
    for done, spec in enumerate(pending, start=1):
        records = sample_room(spec, seed, config)
        with transaction(factory) as session:
            world.add_trajectories(session, records)
        total += len(records)
        if len(records) < per_env:
            short.append(f"{spec.id} ({len(records)})")
        progress(done, len(pending))
    return Sampled(rooms=len(pending), trajectories=total, short=short)


def dataset_folder(settings: Settings, typed: str, *, must_exist: bool) -> tuple[str, Path]:
    """Confine a folder an admin typed to ``settings.datasets_dir``.

    ``typed`` is relative to that root (or absolute inside it). Refused with
    :class:`Invalid` (field ``path``): empty names, ``..``, absolute paths
    outside the root, and paths that leave it through a symbolic link; with
    ``must_exist``, a folder that is not there. Returns the path relative to
    the root (what a job's payload carries) and the resolved absolute folder.
    """
    text = typed.strip()
    if not text or len(text) > MAX_FOLDER_CHARS or "\x00" in text or "\\" in text:
        raise Invalid(
            f"name a folder under {settings.datasets_dir}: 1 to {MAX_FOLDER_CHARS} characters, "
            "no backslashes",
            field="path",
        )
    pure = PurePosixPath(text)
    if ".." in pure.parts:
        raise Invalid("'..' is not allowed in a dataset folder", field="path")
    root = settings.datasets_dir.resolve()
    candidate = Path(pure) if pure.is_absolute() else root / pure
    inside = (root, settings.datasets_dir.absolute())  # resolved, and as configured
    if pure.is_absolute() and not any(candidate.is_relative_to(r) for r in inside):
        raise Invalid(f"{text} is outside the datasets folder {root}", field="path")
    resolved = candidate.resolve()
    if not resolved.is_relative_to(root):
        raise Invalid(f"{text} leads outside the datasets folder {root}", field="path")
    if resolved == root:
        raise Invalid(
            "name a folder inside the datasets folder, not the folder itself", field="path"
        )
    if must_exist and not resolved.is_dir():
        raise Invalid(f"no folder {text} in the datasets folder {root}", field="path")
    if not must_exist and resolved.exists() and not resolved.is_dir():
        raise Invalid(f"{text} in the datasets folder is a file, not a folder", field="path")
    return resolved.relative_to(root).as_posix(), resolved


def export_to(
    factory: SessionFactory, settings: Settings, relative: str, *, progress: Progress = _no_progress
) -> dict[str, int]:
    """Export the whole dataset into ``relative`` under the datasets folder (checked again)."""
    _, folder = dataset_folder(settings, relative, must_exist=False)
    progress(0, 1)
    with transaction(factory) as session:
        counts = datasets.export_dataset(session, folder)
    progress(1, 1)
    return counts


def import_from(
    factory: SessionFactory, settings: Settings, relative: str, *, progress: Progress = _no_progress
) -> dict[str, int | bool]:
    """Import ``relative`` under the datasets folder (checked again): all of it or nothing.

    A dataset whose every environment, trajectory and label is already stored
    (this job's earlier attempt got that far) counts as imported, with
    ``already_present``; one that clashes only in part raises
    :class:`app.services.world.AlreadyExists`.
    """
    _, folder = dataset_folder(settings, relative, must_exist=True)
    progress(0, 1)
    try:
        with transaction(factory) as session:
            counts: dict[str, int | bool] = dict(datasets.import_dataset(session, folder))
    except world.AlreadyExists:
        dataset = read_dataset(folder)
        with factory() as session:
            present = (
                _all_stored(session, Environment.id, [r.id for r in dataset.environments])
                and _all_stored(session, Trajectory.id, [r.id for r in dataset.trajectories])
                and _all_stored(
                    session, LabelSubmission.client_submission_id, [r.id for r in dataset.labels]
                )
            )
        if not present:
            raise
        counts = {
            "environments": len(dataset.environments),
            "trajectories": len(dataset.trajectories),
            "labels": len(dataset.labels),
            "already_present": True,
        }
    progress(1, 1)
    return counts


def _all_stored(session: Session, column: InstrumentedAttribute[str], ids: list[str]) -> bool:
    if not ids:
        return True
    found = session.scalar(select(func.count()).where(column.in_(ids)))
    return found == len(set(ids))
