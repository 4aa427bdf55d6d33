"""Datasets: generating rooms and trajectories, and the JSON Lines layout on disk.

A dataset directory holds (see ``docs/dataset.md``)::

    dataset.json          {"format": "planit-dataset", "version": 1, "counts": {...}}
    environments.jsonl    one EnvironmentRecord per line, sorted by id
    trajectories.jsonl    one TrajectoryRecord per line, sorted by id
    labels.jsonl          one LabelRecord per line, sorted by id

Lines are compact JSON with keys in a fixed order, so exporting the same data
twice gives byte-identical files.
"""

from __future__ import annotations

import datetime as dt
import json
import zlib
from collections.abc import Callable, Container, Generator, Iterable, Iterator, Sequence
from dataclasses import dataclass
from operator import attrgetter
from pathlib import Path
from typing import Annotated, Any, Literal, Protocol, TypeVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from planit.planning.sampler import (
    SampledTrajectory,
    SamplerConfig,
    is_navigable,
    sample_trajectories,
)
from planit.world.describe import describe
from planit.world.generator import generate_environment
from planit.world.spec import EnvironmentSpec, Identifier

FORMAT = "planit-dataset"
VERSION = 1
FILES = ("environments.jsonl", "trajectories.jsonl", "labels.jsonl")
MANIFEST = "dataset.json"

Seconds = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class Record(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class EnvironmentRecord(Record):
    id: Identifier
    description: str = ""
    seed: int | None = None
    spec: EnvironmentSpec

    @model_validator(mode="after")
    def _ids_agree(self) -> EnvironmentRecord:
        if self.spec.id != self.id:
            raise ValueError(f"spec.id: {self.spec.id!r} differs from the record's id {self.id!r}")
        return self


class SegmentRecord(Record):
    start_s: Seconds
    end_s: Seconds
    label: Literal["bad", "neutral", "good"]

    @model_validator(mode="after")
    def _ordered(self) -> SegmentRecord:
        if not self.start_s < self.end_s:
            raise ValueError(f"end_s: {self.end_s} is not after start_s {self.start_s}")
        return self


class TrajectoryRecord(Record):
    id: Identifier
    environment_id: Identifier
    speed_mps: Annotated[float, Field(gt=0, allow_inf_nan=False)]
    length_m: Annotated[float, Field(ge=0, allow_inf_nan=False)]
    duration_s: Annotated[float, Field(gt=0, allow_inf_nan=False)]
    seed: int | None = None
    source: str = "sampled"
    waypoints: list[tuple[float, float, float, float]] = Field(
        min_length=2, description="x, y, theta, t (metres, radians, seconds)"
    )
    gold_segments: list[SegmentRecord] = Field(default_factory=list)

    @model_validator(mode="after")
    def _times(self) -> TrajectoryRecord:
        t = np.array([w[3] for w in self.waypoints])
        if not np.isfinite(np.asarray(self.waypoints, dtype=float)).all():
            raise ValueError("waypoints: every value must be a finite number")
        if t[0] != 0 or (np.diff(t) <= 0).any():
            raise ValueError("waypoints: times must start at 0 and increase")
        if abs(t[-1] - self.duration_s) > 1e-3:
            raise ValueError(f"duration_s: {self.duration_s} but the last waypoint is at {t[-1]}")
        return self


class AnnotatorRef(Record):
    source: Literal["anonymous", "prolific", "generic", "simulated", "expert"]
    external_id: Annotated[str, Field(min_length=1, max_length=200)]


class LabelRecord(Record):
    id: Annotated[str, Field(min_length=1, max_length=64)]
    trajectory_id: Identifier
    annotator: AnnotatorRef
    source: Literal["crowd", "simulated", "imported"] = "imported"
    excluded: bool = False
    created_at: dt.datetime
    segments: list[SegmentRecord] = Field(min_length=1)


#: What a manifest may count: a file's name without ``.jsonl``.
Counted = Literal["environments", "trajectories", "labels"]


class Manifest(Record):
    format: Literal["planit-dataset"] = "planit-dataset"
    version: Literal[1] = 1
    counts: dict[Counted, Annotated[int, Field(ge=0)]]


@dataclass(frozen=True)
class Dataset:
    environments: list[EnvironmentRecord]
    trajectories: list[TrajectoryRecord]
    labels: list[LabelRecord]


# -- generation -----------------------------------------------------------------


def stable_rng(seed: int, key: str, stream: int = 0) -> np.random.Generator:
    """A generator that depends only on ``seed``, ``key`` and ``stream``, not on call order."""
    return np.random.default_rng([seed, zlib.crc32(key.encode()), stream])


def environment_id(category: str, seed: int, index: int) -> str:
    """The id of room ``index`` of ``category`` generated with ``seed``."""
    return f"{category.replace('_', '-')}-s{seed}-{index:03d}"


def environment_ids(n_bedrooms: int, n_living_rooms: int, seed: int) -> list[str]:
    """The ids :func:`generate_rooms` gives, in its order, without generating anything."""
    return [
        environment_id(category, seed, index)
        for category, count in (("bedroom", n_bedrooms), ("living_room", n_living_rooms))
        for index in range(count)
    ]


def generate_rooms(
    n_bedrooms: int,
    n_living_rooms: int,
    seed: int,
    progress: Callable[[EnvironmentRecord], None] | None = None,
    *,
    free_standing_seat: float = 0.0,
    skip_ids: Container[str] = frozenset(),
) -> list[EnvironmentRecord]:
    """Navigable rooms with descriptions; the same arguments give the same rooms.

    Rooms whose id is in ``skip_ids`` are not generated (nor reported to ``progress``);
    each room has its own random stream, so skipping some leaves the others as they were.

    ``free_standing_seat``: the probability that a living room also gets a seat
    standing free in the floor with a TV watcher on it (see
    :func:`planit.world.generator.generate_environment`); its draws come from
    stream 2 of the room's :func:`stable_rng`, so at 0 the rooms are the default ones.
    """
    rooms: list[EnvironmentRecord] = []
    for category, count in (("bedroom", n_bedrooms), ("living_room", n_living_rooms)):
        for index in range(count):
            env_id = environment_id(category, seed, index)
            if env_id in skip_ids:
                continue
            title = f"{category.replace('_', ' ').capitalize()} {index + 1}"
            spec = generate_environment(
                category,
                stable_rng(seed, env_id),
                env_id=env_id,
                name=title,
                accept=is_navigable,
                free_standing_seat=free_standing_seat,
                seat_rng=stable_rng(seed, env_id, stream=2) if free_standing_seat > 0 else None,
            )
            record = EnvironmentRecord(id=env_id, description=describe(spec), seed=seed, spec=spec)
            rooms.append(record)
            if progress:
                progress(record)
    return rooms


def trajectory_records(
    spec: EnvironmentSpec,
    trajectories: Iterable[SampledTrajectory],
    *,
    seed: int,
    speed_mps: float,
) -> list[TrajectoryRecord]:
    """Records with stable ids ``<environment id>-t00``, ``-t01``…"""
    return [
        TrajectoryRecord(
            id=f"{spec.id}-t{i:02d}",
            environment_id=spec.id,
            speed_mps=speed_mps,
            length_m=round(t.length_m, 4),
            duration_s=round(t.duration_s, 4),
            seed=seed,
            waypoints=[(float(w[0]), float(w[1]), float(w[2]), float(w[3])) for w in t.waypoints],
        )
        for i, t in enumerate(trajectories)
    ]


def sample_room(spec: EnvironmentSpec, seed: int, config: SamplerConfig) -> list[TrajectoryRecord]:
    """Diverse trajectories for one room, reproducible from ``seed`` and the room's id."""
    sampled = sample_trajectories(spec, stable_rng(seed, spec.id, stream=1), config)
    return trajectory_records(spec, sampled, seed=seed, speed_mps=config.speed_mps)


# -- JSON Lines -----------------------------------------------------------------


def encode_line(record: BaseModel) -> str:
    """Compact JSON with the model's field order: the same record, the same bytes."""
    return json.dumps(record.model_dump(mode="json"), separators=(",", ":"), ensure_ascii=False)


def write_dataset(dataset: Dataset, directory: Path) -> dict[str, int]:
    """Write the dataset's files atomically into ``directory``; returns the counts."""
    directory.mkdir(parents=True, exist_ok=True)
    by_id = attrgetter("id")
    groups: dict[str, list[Any]] = {
        "environments.jsonl": sorted(dataset.environments, key=by_id),
        "trajectories.jsonl": sorted(dataset.trajectories, key=by_id),
        "labels.jsonl": sorted(dataset.labels, key=by_id),
    }
    counts = {name.removesuffix(".jsonl"): len(rows) for name, rows in groups.items()}
    for name, rows in groups.items():
        _write_atomic(directory / name, "".join(encode_line(r) + "\n" for r in rows))
    manifest = Manifest.model_validate({"counts": counts})
    _write_atomic(directory / MANIFEST, encode_line(manifest) + "\n")
    return counts


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


class DatasetError(ValueError):
    """A dataset that cannot be read; ``problems`` lists every ``file:line: field: why``."""

    def __init__(self, problems: list[str]) -> None:
        self.problems = problems
        shown = "\n".join(problems[:20])
        more = f"\n… and {len(problems) - 20} more" if len(problems) > 20 else ""
        super().__init__(f"{len(problems)} problem(s) in the dataset:\n{shown}{more}")


R = TypeVar("R", bound=Record)


def read_dataset(directory: Path) -> Dataset:
    """Read and validate a dataset directory; raises :class:`DatasetError` naming each problem.

    The manifest (``dataset.json``) is optional; when there is one, a bad one (an
    unknown format or version) stops the reading at once (the files could mean
    anything), and the counts it gives must be those of the files.
    """
    problems: list[str] = []
    if not directory.is_dir():
        raise DatasetError([f"{directory}: not a directory"])
    manifest = read_manifest(directory)
    if not (directory / "environments.jsonl").exists():
        raise DatasetError([f"{directory}: no environments.jsonl"])
    environments = list(_read_lines(directory / "environments.jsonl", EnvironmentRecord, problems))
    trajectories = list(_read_lines(directory / "trajectories.jsonl", TrajectoryRecord, problems))
    labels = list(_read_lines(directory / "labels.jsonl", LabelRecord, problems))
    problems.extend(_reference_problems(environments, trajectories, labels))
    if manifest is not None and not problems:
        # Only for readable files: a bad line would make every count look wrong too.
        found = {"environments": len(environments), "trajectories": len(trajectories)}
        problems.extend(_count_problems(manifest, {**found, "labels": len(labels)}))
    if problems:
        raise DatasetError(problems)
    return Dataset(environments, trajectories, labels)


def read_manifest(directory: Path) -> Manifest | None:
    """``directory``'s ``dataset.json``, checked; ``None`` when there is none.

    Raises :class:`DatasetError` (``dataset.json:1: field: why``) for a manifest
    that is not one of this format and version.
    """
    path = directory / MANIFEST
    if not path.exists():
        return None
    try:
        # One JSON document, which a person may have written on several lines: line 1.
        return Manifest.model_validate_json(path.read_bytes())
    except ValidationError as exc:
        raise DatasetError(list(_problems(MANIFEST, 1, exc))) from None
    except OSError as exc:  # a folder of that name, no permission
        raise DatasetError([f"{MANIFEST}: {exc.strerror or exc}"]) from None


def _count_problems(manifest: Manifest, found: dict[str, int]) -> Iterator[str]:
    for name, said in manifest.counts.items():
        if found[name] != said:
            yield (
                f"{MANIFEST}:1: counts.{name}: says {said}, but {name}.jsonl "
                f"has {found[name]} record(s)"
            )


def _read_lines(path: Path, model: type[R], problems: list[str]) -> Iterator[R]:
    if not path.exists():
        return
    try:
        yield from _parse_lines(path, model, problems)
    except UnicodeDecodeError:
        problems.append(f"{path.name}: not UTF-8 text")
    except OSError as exc:  # a directory in its place, unreadable
        problems.append(f"{path.name}: {exc.strerror or exc}")


def _parse_lines(path: Path, model: type[R], problems: list[str]) -> Iterator[R]:
    with path.open(encoding="utf-8") as handle:
        for number, line in enumerate(handle, start=1):
            if not line.strip():
                continue
            try:
                yield model.model_validate_json(line)
            except ValidationError as exc:
                problems.extend(_problems(path.name, number, exc))


def _problems(name: str, number: int, exc: ValidationError) -> Iterator[str]:
    for error in exc.errors():
        where = ".".join(str(p) for p in error["loc"])
        message = error["msg"].removeprefix("Value error, ")
        yield f"{name}:{number}: {where + ': ' if where else ''}{message}"


def _reference_problems(
    environments: list[EnvironmentRecord],
    trajectories: list[TrajectoryRecord],
    labels: list[LabelRecord],
) -> Iterator[str]:
    env_ids = yield from _unique_ids("environments.jsonl", environments)
    trajectory_ids = yield from _unique_ids("trajectories.jsonl", trajectories)
    yield from _unique_ids("labels.jsonl", labels)
    for i, traj in enumerate(trajectories, start=1):
        if traj.environment_id not in env_ids:
            yield (
                f"trajectories.jsonl:{i}: environment_id: "
                f"unknown environment {traj.environment_id!r}"
            )
    for i, label in enumerate(labels, start=1):
        if label.trajectory_id not in trajectory_ids:
            yield f"labels.jsonl:{i}: trajectory_id: unknown trajectory {label.trajectory_id!r}"


class _HasId(Protocol):
    @property
    def id(self) -> str: ...


def _unique_ids(name: str, records: Sequence[_HasId]) -> Generator[str, None, set[str]]:
    """Yield a problem per repeated id in ``name``; return the set of ids."""
    seen: set[str] = set()
    for i, record in enumerate(records, start=1):
        if record.id in seen:
            yield f"{name}:{i}: id: {record.id!r} appears twice"
        seen.add(record.id)
    return seen
