"""Annotators arriving (anonymously or from a crowd platform) and their labeling sessions.

An arrival's id (cookie, Prolific PID, worker id) is stored for attribution and
trusted for nothing else. What authorises a browser is the random session token
handed to it when the session starts; only its sha256 is stored. The anonymous
id's cookie is signed with the service's secret key (:mod:`app.services.signing`):
a cookie that does not verify counts as no cookie, and the browser gets a new id.
"""

from __future__ import annotations

import datetime as dt
import functools
import hashlib
import re
import secrets
from collections.abc import Mapping
from dataclasses import dataclass

from sqlalchemy import Select, String, bindparam, func, select
from sqlalchemy.dialects.postgresql import insert as postgresql_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session
from sqlalchemy.orm.attributes import set_committed_value
from sqlalchemy.sql.dml import ReturningInsert

from app.models import (
    Annotator,
    AnnotatorSource,
    Assignment,
    AssignmentStatus,
    LabelingSession,
    SessionStatus,
)
from app.services.core_dml import insert_persistent, update_by_id
from app.services.errors import Invalid, Unauthorized
from app.services.signing import sign, unsign
from app.services.text import control_character

#: Longest platform id we store; longer ones are refused rather than truncated.
MAX_EXTERNAL_ID = 200

#: Query-string names crowd platforms use. Prolific sends all three of its own;
#: MTurk-style integrations send a worker and an assignment id.
PROLIFIC_PARAMS = ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID")
GENERIC_WORKER_PARAMS = ("worker_id", "workerId")
GENERIC_ASSIGNMENT_PARAMS = ("assignment_id", "assignmentId")
PLATFORM_PARAMS = (*PROLIFIC_PARAMS, *GENERIC_WORKER_PARAMS, *GENERIC_ASSIGNMENT_PARAMS)


@dataclass(frozen=True)
class Arrival:
    """Who says they are arriving, and from where."""

    source: AnnotatorSource
    external_id: str
    study_id: str | None = None
    platform_session_id: str | None = None
    platform_assignment_id: str | None = None


def _param(params: Mapping[str, str], *names: str) -> str | None:
    for name in names:
        value = (params.get(name) or "").strip()
        if value:
            if len(value) > MAX_EXTERNAL_ID:
                raise Invalid(
                    f"{name} is {len(value)} characters long; "
                    f"at most {MAX_EXTERNAL_ID} are accepted",
                    field=name,
                )
            found = control_character(value)
            if found is not None:
                raise Invalid(
                    f"{name} must not contain control characters; found {found}. "
                    "Follow the study's link again",
                    field=name,
                )
            return value
    return None


def platform_params(params: Mapping[str, str]) -> dict[str, str]:
    """The platform parameters present in a query string, to carry through a form.

    Invalid (with the parameter's name) when one is too long or holds a control
    character, so that nothing of the kind is carried, shown or stored.
    """
    for name in PLATFORM_PARAMS:
        _param(params, name)
    return {name: params[name] for name in PLATFORM_PARAMS if params.get(name)}


def arrival_from_params(params: Mapping[str, str], anonymous_id: str) -> Arrival:
    """Who arrives: a Prolific participant, a generic platform worker, or ``anonymous_id``."""
    pid = _param(params, "PROLIFIC_PID")
    if pid:
        return Arrival(
            AnnotatorSource.prolific,
            pid,
            study_id=_param(params, "STUDY_ID"),
            platform_session_id=_param(params, "SESSION_ID"),
        )
    worker = _param(params, *GENERIC_WORKER_PARAMS)
    if worker:
        return Arrival(
            AnnotatorSource.generic,
            worker,
            platform_assignment_id=_param(params, *GENERIC_ASSIGNMENT_PARAMS),
        )
    return Arrival(AnnotatorSource.anonymous, anonymous_id)


def touch_annotator(
    session: Session, source: AnnotatorSource, external_id: str, now: dt.datetime
) -> int:
    """The id of the annotator with this (source, external id), created if new, seen at
    ``now``: one statement, safe under concurrency."""
    annotator_id: int | None = session.scalar(
        _touch_statement(session.get_bind().dialect.name),
        {"source": source, "external_id": external_id, "last_seen_at": now},
    )
    assert annotator_id is not None  # an upsert always returns its row
    return annotator_id


@functools.cache
def _touch_statement(dialect: str) -> ReturningInsert[int]:
    insert = postgresql_insert if dialect == "postgresql" else sqlite_insert
    stmt = insert(Annotator).values(
        source=bindparam("source", type_=Annotator.source.type),
        external_id=bindparam("external_id", type_=String),
        n_gold_scored=0,
        last_seen_at=bindparam("last_seen_at", type_=Annotator.last_seen_at.type),
    )
    return stmt.on_conflict_do_update(
        index_elements=["source", "external_id"],
        set_={"last_seen_at": stmt.excluded.last_seen_at},
    ).returning(Annotator.id)


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def start_session(
    session: Session,
    arrival: Arrival,
    *,
    n_tasks: int,
    now: dt.datetime,
    address_hash: str | None = None,
) -> tuple[LabelingSession, str]:
    """Open a labeling session of ``n_tasks`` videos; returns it and its secret token.

    ``address_hash`` is the keyed hash of the client address it starts from
    (:func:`app.api.limits.address_hash`), which caps live reservations per address.
    """
    annotator_id = touch_annotator(session, arrival.source, arrival.external_id, now)
    token = secrets.token_urlsafe(32)
    # One Core INSERT ... RETURNING gives the persistent row (app.services.core_dml).
    labeling = insert_persistent(
        session,
        LabelingSession,
        {
            "annotator_id": annotator_id,
            "status": SessionStatus.active,
            "n_tasks": n_tasks,
            "study_id": arrival.study_id,
            "platform_session_id": arrival.platform_session_id,
            "platform_assignment_id": arrival.platform_assignment_id,
            "consented_at": now,
            "token_hash": hash_token(token),
            "address_hash": address_hash,
            # Generated now, shown only once the session is complete.
            "completion_code": secrets.token_hex(4).upper(),
            "created_at": now,
        },
    )
    return labeling, token


def session_by_token(session: Session, token: str) -> LabelingSession | None:
    return session.scalars(_session_by_token_query(), {"token_hash": hash_token(token)}).first()


@functools.cache
def _session_by_token_query() -> Select[LabelingSession]:
    # Built once: every crowd call starts with it. The token hash is unique.
    return select(LabelingSession).where(
        LabelingSession.token_hash == bindparam("token_hash", type_=String)
    )


def authenticate(session: Session, token: str | None) -> LabelingSession:
    """The labeling session ``token`` belongs to; Unauthorized if none."""
    labeling = None if token is None else session_by_token(session, token)
    if labeling is None:
        raise Unauthorized(
            "no labeling session: start one at /crowd (or POST /api/v1/crowd/sessions) "
            "and send its token as the planit_session cookie or a Bearer token"
        )
    return labeling


def optional_session(session: Session, token: str | None) -> LabelingSession | None:
    return None if token is None else session_by_token(session, token)


def tasks_done(session: Session, labeling: LabelingSession) -> int:
    """How many of the session's tasks have been submitted."""
    return (
        session.scalar(
            select(func.count())
            .select_from(Assignment)
            .where(
                Assignment.session_id == labeling.id,
                Assignment.status == AssignmentStatus.submitted,
            )
        )
        or 0
    )


def complete_session(session: Session, labeling: LabelingSession, now: dt.datetime) -> None:
    """Mark the session finished; its completion code may now be shown."""
    if labeling.status is not SessionStatus.completed:
        # A Core UPDATE and the object told it is what is stored: no unit-of-work flush.
        session.execute(
            update_by_id(LabelingSession, ("status", "completed_at")),
            {"row_id": labeling.id, "status": SessionStatus.completed, "completed_at": now},
        )
        set_committed_value(labeling, "status", SessionStatus.completed)
        set_committed_value(labeling, "completed_at", now)


def completion_url(template: str | None, labeling: LabelingSession) -> str | None:
    """The configured return address with the session's completion code filled in."""
    if not template or labeling.completion_code is None:
        return None
    return template.replace("{code}", labeling.completion_code)


def new_anonymous_id() -> str:
    """A fresh id for an annotator who arrives without a platform id."""
    return f"anon-{secrets.token_hex(12)}"


#: What :func:`new_anonymous_id` makes; a signed cookie holding anything else is refused.
ANONYMOUS_ID = re.compile(r"anon-[0-9a-f]{24}")
#: Signing label of the anonymous annotator's cookie.
ANNOTATOR_COOKIE_LABEL = "annotator-cookie"


def anonymous_cookie(secret: str, anonymous_id: str) -> str:
    """The cookie value naming ``anonymous_id``: the id and its HMAC under ``secret``."""
    return sign(secret, ANNOTATOR_COOKIE_LABEL, anonymous_id)


def anonymous_id_from_cookie(secret: str, cookie: str | None) -> str | None:
    """The anonymous id a genuine cookie names; None when absent, malformed or tampered."""
    value = unsign(secret, ANNOTATOR_COOKIE_LABEL, cookie)
    return value if value is not None and ANONYMOUS_ID.fullmatch(value) else None
