"""Closed vocabularies stored as short strings with CHECK constraints."""

from __future__ import annotations

from enum import StrEnum
from typing import Any

from sqlalchemy import Enum


class EnvironmentCategory(StrEnum):
    """A navigation room (bedroom, living room) or a manipulation scene (docs/manipulation.md)."""

    bedroom = "bedroom"
    living_room = "living_room"
    manipulation = "manipulation"


#: The categories whose ``Environment.spec`` is a navigation ``EnvironmentSpec``.
NAVIGATION_CATEGORIES = (EnvironmentCategory.bedroom, EnvironmentCategory.living_room)


class SegmentLabel(StrEnum):
    """What an annotator says of a stretch of video. Scores: bad 1, neutral 3, good 5."""

    bad = "bad"
    neutral = "neutral"
    good = "good"


class AnnotatorSource(StrEnum):
    """Where an annotator came from; their external id is unique within it."""

    anonymous = "anonymous"
    prolific = "prolific"
    generic = "generic"
    simulated = "simulated"
    expert = "expert"


class LabelSource(StrEnum):
    crowd = "crowd"
    simulated = "simulated"
    imported = "imported"


class SessionStatus(StrEnum):
    active = "active"
    completed = "completed"


class AssignmentStatus(StrEnum):
    reserved = "reserved"
    submitted = "submitted"
    expired = "expired"


class JobStatus(StrEnum):
    queued = "queued"
    running = "running"
    done = "done"
    failed = "failed"


def enum_column(enum: type[StrEnum], name: str) -> Enum:
    """A portable string column restricted to ``enum``'s values by a named CHECK."""
    values: Any = lambda e: [m.value for m in e]  # noqa: E731
    return Enum(
        enum,
        name=name,
        native_enum=False,
        create_constraint=True,
        length=max(len(m.value) for m in enum),
        values_callable=values,
        validate_strings=True,
    )
