"""The annotators' pages: entry and consent, labeling, waiting, completion.

They drive the same services as the JSON API (:mod:`app.api.crowd`); the
labeling page posts its segments to ``POST /api/v1/labels``.
"""

from __future__ import annotations

import json
from typing import Annotated, Any

from fastapi import APIRouter, Form, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from pydantic import BaseModel
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.api.crowd import progress, set_session_cookie
from app.api.deps import (
    ANNOTATOR_COOKIE,
    SessionDep,
    SessionTokenDep,
    SettingsDep,
)
from app.api.limits import HandoutLimit, StartLimit, address_hash, client_address
from app.models import SessionStatus, Video, utcnow
from app.services import annotators
from app.services.assignment import AnnotatorBanned
from app.services.errors import Invalid
from app.settings import Settings
from app.web import templates

router = APIRouter(include_in_schema=False)

#: An anonymous annotator keeps their id across visits for a year.
ANNOTATOR_COOKIE_MAX_AGE_S = 365 * 24 * 3600


class StartForm(BaseModel):
    consent: str | None = None
    PROLIFIC_PID: str | None = None
    STUDY_ID: str | None = None
    SESSION_ID: str | None = None
    worker_id: str | None = None
    workerId: str | None = None  # noqa: N815 - the platforms' spelling
    assignment_id: str | None = None
    assignmentId: str | None = None  # noqa: N815


def _redirect(url: str) -> RedirectResponse:
    return RedirectResponse(url, status_code=status.HTTP_303_SEE_OTHER)


def _entry(
    request: Request,
    session: Session,
    settings: Settings,
    token: str | None,
    platform: dict[str, str],
    error: str | None = None,
    status_code: int = 200,
) -> HTMLResponse:
    n_ready = session.scalar(select(func.count()).select_from(Video)) or 0
    labeling = annotators.optional_session(session, token)
    resume = labeling is not None and labeling.status is not SessionStatus.completed
    return templates.TemplateResponse(
        request,
        "crowd/entry.html",
        {
            "n_tasks": settings.crowd_tasks_per_session,
            "n_ready": n_ready,
            "platform": platform,
            "error": error,
            "resume": resume,
        },
        status_code=status_code,
    )


@router.get("/")
def home() -> RedirectResponse:
    return _redirect("/crowd")


@router.get("/crowd", response_class=HTMLResponse)
def entry(
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    token: SessionTokenDep,
) -> HTMLResponse:
    """What the task is, what the labels mean, consent and Start."""
    platform = annotators.platform_params(request.query_params)
    return _entry(request, session, settings, token, platform)


@router.post("/crowd/start", response_model=None, dependencies=[StartLimit])
def start(
    request: Request,
    form: Annotated[StartForm, Form()],
    session: SessionDep,
    settings: SettingsDep,
    token: SessionTokenDep,
) -> Response:
    params = {k: v for k, v in form.model_dump(exclude={"consent"}).items() if v}
    if form.consent != "yes":
        return _entry(
            request,
            session,
            settings,
            token,
            annotators.platform_params(params),
            error="Please tick the box to agree before you start.",
            status_code=status.HTTP_422_UNPROCESSABLE_CONTENT,
        )
    anonymous_id = request.cookies.get(ANNOTATOR_COOKIE) or annotators.new_anonymous_id()
    try:
        arrival = annotators.arrival_from_params(params, anonymous_id=anonymous_id[:200])
    except Invalid as exc:
        return _entry(request, session, settings, token, {}, error=str(exc), status_code=422)
    _, token = annotators.start_session(
        session,
        arrival,
        n_tasks=settings.crowd_tasks_per_session,
        now=utcnow(),
        address_hash=address_hash(settings, client_address(request)),
    )
    response = _redirect("/crowd/task")
    set_session_cookie(response, token, settings)
    response.set_cookie(
        ANNOTATOR_COOKIE,
        anonymous_id,
        max_age=ANNOTATOR_COOKIE_MAX_AGE_S,
        httponly=True,
        samesite="lax",
    )
    return response


def _script_json(data: dict[str, Any]) -> str:
    """JSON safe to place inside a ``<script>`` element."""
    return json.dumps(data).replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


@router.get("/crowd/task", response_model=None, dependencies=[HandoutLimit])
def task_page(
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    token: SessionTokenDep,
) -> Response:
    """The labeling page of the session's current task.

    Over the hand-out limits, or at the per-address reservation cap, a 429 page
    that says when to try again (:mod:`app.api.limits`).
    """
    labeling = annotators.optional_session(session, token)
    if labeling is None:
        return _redirect("/crowd")
    try:
        state = progress(session, labeling, settings)
    except AnnotatorBanned:
        return templates.TemplateResponse(
            request, "crowd/no_tasks.html", {}, status_code=status.HTTP_403_FORBIDDEN
        )
    if state.completed:
        return _redirect("/crowd/done")
    if state.task is None:
        return templates.TemplateResponse(
            request, "crowd/waiting.html", {"n_done": state.n_done, "n_tasks": state.n_tasks}
        )
    config = state.task.model_dump(mode="json") | {
        "submit_url": "/api/v1/labels",
        "next_url": "/crowd/task",
    }
    return templates.TemplateResponse(
        request, "crowd/task.html", {"task": state.task, "config": _script_json(config)}
    )


@router.post("/crowd/finish", response_model=None)
def finish(session: SessionDep, token: SessionTokenDep) -> Response:
    """End a session early (no more videos for now); it needs one labelled video."""
    labeling = annotators.optional_session(session, token)
    if labeling is None:
        return _redirect("/crowd")
    if annotators.tasks_done(session, labeling) > 0:
        annotators.complete_session(session, labeling, utcnow())
        return _redirect("/crowd/done")
    return _redirect("/crowd/task")


@router.get("/crowd/done", response_model=None)
def done(
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    token: SessionTokenDep,
) -> Response:
    """The completion code (and the platform's return link) of a finished session."""
    labeling = annotators.optional_session(session, token)
    if labeling is None:
        return _redirect("/crowd")
    if labeling.status is not SessionStatus.completed:
        return _redirect("/crowd/task")
    return templates.TemplateResponse(
        request,
        "crowd/done.html",
        {
            "n_done": annotators.tasks_done(session, labeling),
            "code": labeling.completion_code,
            "url": annotators.completion_url(settings.crowd_completion_url, labeling),
        },
    )
