"""Dependencies of the HTTP layer, as ``Annotated`` aliases.

``SessionDep`` is one transaction per request, committed at the edge: after the
route returns and *before* the response is sent (``scope="function"``), so a
2xx is only ever sent for work that is durably in the database. A route that
raises rolls everything back.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from sqlalchemy import Engine
from sqlalchemy.orm import Session

from app.db import SessionFactory, transaction
from app.models import LabelingSession
from app.services import annotators
from app.settings import Settings


def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


def get_engine(request: Request) -> Engine:
    engine: Engine = request.app.state.engine
    return engine


def get_session(request: Request) -> Iterator[Session]:
    factory: SessionFactory = request.app.state.session_factory
    with transaction(factory) as session:
        yield session


SettingsDep = Annotated[Settings, Depends(get_settings)]
EngineDep = Annotated[Engine, Depends(get_engine)]
SessionDep = Annotated[Session, Depends(get_session, scope="function")]


#: Cookie holding a browser's labeling-session token (see app.services.annotators).
SESSION_COOKIE = "planit_session"
#: Long-lived cookie naming an anonymous annotator across sessions.
ANNOTATOR_COOKIE = "planit_annotator"


def session_token(request: Request) -> str | None:
    """The labeling-session token from a ``Bearer`` header or the session cookie."""
    scheme, _, credentials = request.headers.get("authorization", "").partition(" ")
    if scheme.lower() == "bearer" and credentials.strip():
        return credentials.strip()
    return request.cookies.get(SESSION_COOKIE) or None


def get_optional_labeling_session(
    request: Request, session: SessionDep
) -> LabelingSession | None:
    token = session_token(request)
    return None if token is None else annotators.session_by_token(session, token)


def get_labeling_session(
    labeling: Annotated[LabelingSession | None, Depends(get_optional_labeling_session)],
) -> LabelingSession:
    if labeling is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "no labeling session: start one at /crowd (or POST /api/v1/crowd/sessions) "
            "and send its token as the planit_session cookie or a Bearer token",
        )
    return labeling


OptionalLabelingSessionDep = Annotated[
    LabelingSession | None, Depends(get_optional_labeling_session)
]
LabelingSessionDep = Annotated[LabelingSession, Depends(get_labeling_session)]
