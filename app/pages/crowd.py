"""The annotators' pages: entry and consent, labeling, waiting, completion.

They drive the same services as the JSON API (:mod:`app.api.crowd`); the
labeling page posts its segments to ``POST /api/v1/labels``. Every form carries
a CSRF token and is checked for its origin (:mod:`app.api.csrf`); platform ids
arrive in the query string and are shown back only as escaped form values.
"""

from __future__ import annotations

import json
from typing import Annotated, Any

from fastapi import APIRouter, Form, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from pydantic import BaseModel, Field
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.api.crowd import finish_early, progress, set_session_cookie
from app.api.csrf import form_is_genuine, form_nonce, form_token, set_form_cookie
from app.api.deps import (
    ANNOTATOR_COOKIE,
    SessionDep,
    SessionTokenDep,
    SettingsDep,
)
from app.api.limits import (
    CrowdPageLimit,
    HandoutLimit,
    StartLimit,
    address_hash,
    client_address,
)
from app.models import SessionStatus, Video, utcnow
from app.services import annotators
from app.services.assignment import AnnotatorBanned
from app.services.errors import Conflict, Invalid
from app.settings import Settings
from app.web import templates

router = APIRouter(include_in_schema=False)

#: An anonymous annotator keeps their id across visits for a year.
ANNOTATOR_COOKIE_MAX_AGE_S = 365 * 24 * 3600
#: What a refused form post says; a real page of ours only meets it when its cookie expired.
FORGED_FORM = (
    "This form was not sent from this site's page, or the page is too old: press the button again."
)
#: Longest form field we read (platform ids are refused past 200 characters).
MAX_FIELD = 1000

FormText = Annotated[str | None, Field(max_length=MAX_FIELD)]


class StartForm(BaseModel):
    consent: FormText = None
    csrf_token: FormText = None
    PROLIFIC_PID: FormText = None
    STUDY_ID: FormText = None
    SESSION_ID: FormText = None
    worker_id: FormText = None
    workerId: FormText = None  # noqa: N815 - the platforms' spelling
    assignment_id: FormText = None
    assignmentId: FormText = None  # noqa: N815


class FinishForm(BaseModel):
    csrf_token: FormText = None


def _redirect(url: str) -> RedirectResponse:
    return RedirectResponse(url, status_code=status.HTTP_303_SEE_OTHER)


def _page(
    request: Request,
    settings: Settings,
    name: str,
    context: dict[str, Any],
    status_code: int = status.HTTP_200_OK,
) -> HTMLResponse:
    """A crowd page whose forms carry this browser's CSRF token (the cookie set if new)."""
    nonce = form_nonce(request)
    response = templates.TemplateResponse(
        request,
        name,
        context | {"csrf_token": form_token(settings, nonce)},
        status_code=status_code,
    )
    set_form_cookie(response, nonce, settings)
    return response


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
    return _page(
        request,
        settings,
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


@router.get("/crowd", response_class=HTMLResponse, dependencies=[CrowdPageLimit])
def entry(
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    token: SessionTokenDep,
) -> HTMLResponse:
    """What the task is, what the labels mean, consent and Start.

    Platform ids in the query string are carried through the form; one that is too
    long or holds a control character is refused here (422), not carried.
    """
    try:
        platform = annotators.platform_params(request.query_params)
    except Invalid as exc:
        return _entry(request, session, settings, token, {}, error=str(exc), status_code=422)
    return _entry(request, session, settings, token, platform)


@router.post("/crowd/start", response_model=None, dependencies=[StartLimit])
def start(
    request: Request,
    form: Annotated[StartForm, Form()],
    session: SessionDep,
    settings: SettingsDep,
    token: SessionTokenDep,
) -> Response:
    """Consent given: open a labeling session and go to its first task.

    A post without this browser's CSRF token, or from another site, is refused (403)
    and starts nothing.
    """
    params = {k: v for k, v in form.model_dump(exclude={"consent", "csrf_token"}).items() if v}
    if not form_is_genuine(request, settings, form.csrf_token):
        return _entry(
            request,
            session,
            settings,
            token,
            {},
            error=FORGED_FORM,
            status_code=status.HTTP_403_FORBIDDEN,
        )
    try:
        checked = annotators.platform_params(params)
    except Invalid as exc:
        return _entry(request, session, settings, token, {}, error=str(exc), status_code=422)
    if form.consent != "yes":
        return _entry(
            request,
            session,
            settings,
            token,
            checked,
            error="Please tick the box to agree before you start.",
            status_code=status.HTTP_422_UNPROCESSABLE_CONTENT,
        )
    secret = settings.resolved_secret_key()
    anonymous_id = (
        annotators.anonymous_id_from_cookie(secret, request.cookies.get(ANNOTATOR_COOKIE))
        or annotators.new_anonymous_id()
    )
    arrival = annotators.arrival_from_params(checked, anonymous_id=anonymous_id)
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
        annotators.anonymous_cookie(secret, anonymous_id),
        max_age=ANNOTATOR_COOKIE_MAX_AGE_S,
        httponly=True,
        samesite="lax",
        secure=settings.secure_cookies,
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
        return _page(
            request,
            settings,
            "crowd/waiting.html",
            {"n_done": state.n_done, "n_tasks": state.n_tasks},
        )
    config = state.task.model_dump(mode="json") | {
        "submit_url": "/api/v1/labels",
        "next_url": "/crowd/task",
    }
    return templates.TemplateResponse(
        request, "crowd/task.html", {"task": state.task, "config": _script_json(config)}
    )


@router.post("/crowd/finish", response_model=None, dependencies=[HandoutLimit])
def finish(
    request: Request,
    form: Annotated[FinishForm, Form()],
    session: SessionDep,
    settings: SettingsDep,
    token: SessionTokenDep,
) -> Response:
    """End a session early: only after one labelled video and while no video can be given.

    Otherwise a page says why (409) and leads back to the task; a forged post is
    refused (403).
    """
    labeling = annotators.optional_session(session, token)
    if labeling is None:
        return _redirect("/crowd")
    if not form_is_genuine(request, settings, form.csrf_token):
        return _refused(request, settings, FORGED_FORM, status.HTTP_403_FORBIDDEN)
    try:
        finish_early(session, labeling, settings)
    except AnnotatorBanned:
        return templates.TemplateResponse(
            request, "crowd/no_tasks.html", {}, status_code=status.HTTP_403_FORBIDDEN
        )
    except Conflict as exc:
        # Rolled back with the route's transaction: nothing is reserved by the check.
        session.rollback()
        return _refused(request, settings, str(exc), status.HTTP_409_CONFLICT)
    return _redirect("/crowd/done")


def _refused(request: Request, settings: Settings, message: str, code: int) -> HTMLResponse:
    return _page(request, settings, "crowd/refused.html", {"message": message}, status_code=code)


@router.get("/crowd/done", response_model=None, dependencies=[CrowdPageLimit])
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
