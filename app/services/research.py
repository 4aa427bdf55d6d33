"""What the researchers' API reads: rooms, model versions, and their immutable caches.

A model version's parameters never change once stored, and neither does an
environment's spec, so both are parsed once per process and kept in small
bounded LRU caches (:class:`ResearchCache`), as are the cost maps computed from
them (docs/api.md, "Caching").
"""

from __future__ import annotations

import base64
import binascii
import json
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import Environment, EnvironmentCategory, ModelVersion, Trajectory
from app.models.enums import NAVIGATION_CATEGORIES
from app.services.errors import Invalid, NotFound
from app.services.learning import current_version
from app.services.text import control_character
from app.services.world import is_navigation
from planit.affordance.params import AffordanceParams, params_from_json
from planit.world.spec import EnvironmentSpec

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")

#: Parsed model versions and room specs kept per process (each is a few kB).
PARAMS_CACHE_ENTRIES = 64
SPECS_CACHE_ENTRIES = 256
#: Bytes of cost maps (grids and their encodings) kept per process.
COSTMAP_CACHE_BYTES = 64 * 1024 * 1024


class BoundedCache(Generic[K, V]):
    """A thread-safe LRU bounded by the total ``size`` of its values (entries count 1 each
    by default). A value larger than the bound is never kept."""

    def __init__(self, max_size: int, size: Callable[[V], int] = lambda _v: 1) -> None:
        self._max_size = max_size
        self._size = size
        self._items: OrderedDict[K, tuple[V, int]] = OrderedDict()
        self._total = 0
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, key: K) -> V | None:
        with self._lock:
            item = self._items.get(key)
            if item is None:
                self.misses += 1
                return None
            self._items.move_to_end(key)
            self.hits += 1
            return item[0]

    def put(self, key: K, value: V) -> None:
        size = self._size(value)
        with self._lock:
            old = self._items.pop(key, None)
            if old is not None:
                self._total -= old[1]
            if size > self._max_size:
                return
            self._items[key] = (value, size)
            self._total += size
            while self._total > self._max_size:
                _, (_, evicted) = self._items.popitem(last=False)
                self._total -= evicted

    def __len__(self) -> int:
        return len(self._items)


class KeyedLocks(Generic[K]):
    """One lock per key, kept while a thread holds or waits for it: single flight for
    work that should be done once per key (threads that want the same key take turns)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._locks: dict[K, tuple[threading.Lock, int]] = {}

    @contextmanager
    def hold(self, key: K) -> Iterator[None]:
        with self._lock:
            lock, users = self._locks.get(key, (threading.Lock(), 0))
            self._locks[key] = (lock, users + 1)
        try:
            with lock:
                yield
        finally:
            with self._lock:
                users = self._locks[key][1] - 1
                if users:
                    self._locks[key] = (lock, users)
                else:
                    del self._locks[key]

    def __len__(self) -> int:
        return len(self._locks)


def _nbytes(value: Any) -> int:
    nbytes = getattr(value, "nbytes", None)
    if isinstance(nbytes, int):
        return nbytes
    return len(value) if isinstance(value, bytes) else 1


@dataclass
class ResearchCache:
    """The per-process caches of one app (``app.state.research_cache``)."""

    params: BoundedCache[int, AffordanceParams] = field(
        default_factory=lambda: BoundedCache(PARAMS_CACHE_ENTRIES)
    )
    specs: BoundedCache[str, EnvironmentSpec] = field(
        default_factory=lambda: BoundedCache(SPECS_CACHE_ENTRIES)
    )
    #: (room key, model version, resolution, what) -> a CostMap or encoded bytes.
    costmaps: BoundedCache[tuple[str, int, float, str], Any] = field(
        default_factory=lambda: BoundedCache(COSTMAP_CACHE_BYTES, _nbytes)
    )
    #: Single flight of the cost maps being computed, per (room key, version, resolution, "").
    computing: KeyedLocks[tuple[str, int, float, str]] = field(default_factory=KeyedLocks)


def get_environment(session: Session, environment_id: str) -> Environment:
    """The navigation room ``environment_id``; 404 for none and for a manipulation scene."""
    environment = session.get(Environment, environment_id)
    if environment is None:
        raise NotFound(f"environment {environment_id!r} does not exist")
    if environment.category not in NAVIGATION_CATEGORIES:
        raise NotFound(
            f"environment {environment_id!r} is a manipulation scene, not a navigation room"
        )
    return environment


def stored_spec(session: Session, cache: ResearchCache, environment_id: str) -> EnvironmentSpec:
    """The spec of a stored room (404 if there is none), parsed once per process."""
    spec = cache.specs.get(environment_id)
    if spec is None:
        spec = EnvironmentSpec.model_validate(get_environment(session, environment_id).spec)
        cache.specs.put(environment_id, spec)
    return spec


def resolve_version(session: Session, version_id: int | None) -> ModelVersion:
    """The model version asked for, or the current one; 404 when there is none."""
    if version_id is None:
        version = current_version(session)
        if version is None:
            raise NotFound(
                "no model has been learned yet: label some videos (or run `planit learn`)"
            )
        return version
    found = session.get(ModelVersion, version_id)
    if found is None:
        raise NotFound(f"model version {version_id} does not exist")
    return found


def version_params(cache: ResearchCache, version: ModelVersion) -> AffordanceParams:
    """A version's parameters, parsed once per process."""
    params = cache.params.get(version.id)
    if params is None:
        try:
            params = params_from_json(version.parameters)
        except ValueError as exc:
            raise Invalid(
                f"model version {version.id} cannot be read by this server: {exc}"
            ) from exc
        cache.params.put(version.id, params)
    return params


def encode_cursor(last_id: str) -> str:
    raw = json.dumps({"after": last_id}).encode()
    return base64.urlsafe_b64encode(raw).decode().rstrip("=")


#: The longest id a cursor can hold: a dataset id's (``app.api.params.DATASET_ID_MAX``).
MAX_CURSOR_ID_CHARS = 64


def _after(cursor: str) -> object:
    """What a cursor of ours says to continue after; None for anything else."""
    try:
        raw = base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4))
        return json.loads(raw)["after"]
    except (binascii.Error, ValueError, KeyError, TypeError):
        return None


def _cursor_part(part: object) -> bool:
    # What an id this API gave out looks like (PostgreSQL refuses NUL as a value).
    return (
        isinstance(part, str) and len(part) <= MAX_CURSOR_ID_CHARS and not control_character(part)
    )


def _not_ours() -> Invalid:
    return Invalid("cursor: not a cursor this API gave out (use `next` as is)", field="cursor")


def decode_cursor(cursor: str) -> str:
    """The id a cursor from :func:`encode_cursor` continues after; Invalid (422) otherwise."""
    after = _after(cursor)
    if not isinstance(after, str) or not _cursor_part(after):
        raise _not_ours()
    return after


def encode_picture_cursor(kind: str, key: str) -> str:
    """The cursor of a page of pictures that ended at (``kind``, ``key``)."""
    raw = json.dumps({"after": [kind, key]}).encode()
    return base64.urlsafe_b64encode(raw).decode().rstrip("=")


def decode_picture_cursor(cursor: str) -> tuple[str, str]:
    """The (kind, key) a cursor from :func:`encode_picture_cursor` continues after;
    Invalid (422) otherwise."""
    after = _after(cursor)
    if not isinstance(after, list) or len(after) != 2 or not all(map(_cursor_part, after)):
        raise _not_ours()
    return after[0], after[1]


def environment_page(
    session: Session, *, limit: int, cursor: str | None, category: EnvironmentCategory | None
) -> tuple[list[Environment], str | None]:
    """Up to ``limit`` rooms in id order after ``cursor``, and the cursor of the next page."""
    query = select(Environment).where(is_navigation()).order_by(Environment.id).limit(limit + 1)
    if cursor is not None:
        query = query.where(Environment.id > decode_cursor(cursor))
    if category is not None:
        query = query.where(Environment.category == category)
    rows = list(session.scalars(query))
    if len(rows) > limit:
        return rows[:limit], encode_cursor(rows[limit - 1].id)
    return rows, None


def count_trajectories(session: Session, environment_id: str) -> int:
    return (
        session.scalar(
            select(func.count())
            .select_from(Trajectory)
            .where(Trajectory.environment_id == environment_id)
        )
        or 0
    )
