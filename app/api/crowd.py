"""The crowd API: start a labeling session, get the current task, see progress.

The labeling pages (:mod:`app.pages.crowd`) use the same functions, so a page
and a script driving the API see one behaviour.
"""

from __future__ import annotations

import functools
from typing import Any

from fastapi import APIRouter, HTTPException, Request, Response, status
from sqlalchemy import Select, String, bindparam, select
from sqlalchemy.orm import Session

from app.api.crowd_calls import HandoutCallDep, StartCallDep
from app.api.csrf import JsonPostTokenDep
from app.api.deps import (
    SESSION_COOKIE,
    SessionDep,
    SettingsDep,
    in_transaction,
)
from app.api.limits import (
    RATE_LIMIT_RESPONSES,
    HandoutLimit,
    address_hash,
    client_address,
)
from app.api.responses import model_response
from app.models import (
    Assignment,
    Environment,
    LabelingSession,
    SessionStatus,
    Trajectory,
    Video,
    utcnow,
)
from app.schemas.crowd import (
    EnvironmentOut,
    ProgressOut,
    SessionOut,
    SessionStartIn,
    TaskOut,
    VideoOut,
)
from app.services import annotators, assignment
from app.services.errors import Conflict
from app.settings import Settings

router = APIRouter(prefix="/api/v1/crowd", tags=["crowd"])


def media_url(path: str | None) -> str | None:
    return None if path is None else f"/media/{path}"


@functools.cache
def _task_query() -> Select[*tuple[Any, ...]]:
    """The video and the four environment columns a task shows, for ``:trajectory_id``:
    not the trajectory's waypoints, nor the environment's spec. Built once."""
    return (
        select(
            Video.id.label("video_id"),
            Video.path,
            Video.poster_path,
            Video.fps,
            Video.n_frames,
            Video.duration_s,
            Video.width,
            Video.height,
            Environment.id,
            Environment.name,
            Environment.category,
            Environment.description,
        )
        .select_from(Trajectory)
        .join(Environment, Trajectory.environment_id == Environment.id)
        .outerjoin(Video, Video.trajectory_id == Trajectory.id)
        .where(Trajectory.id == bindparam("trajectory_id", type_=String))
    )


def task_out(session: Session, task: Assignment, n_tasks: int) -> TaskOut:
    row = session.execute(_task_query(), {"trajectory_id": task.trajectory_id}).one()
    if row.video_id is None:
        raise Conflict(
            f"trajectory {task.trajectory_id!r} has no video yet, so it cannot be labelled"
        )
    return TaskOut(
        assignment_id=task.id,
        trajectory_id=task.trajectory_id,
        position=task.position,
        n_tasks=n_tasks,
        expires_at=task.expires_at,
        video=VideoOut(
            url=f"/media/{row.path}",  # served with Range support (app.main)
            poster_url=media_url(row.poster_path),
            fps=row.fps,
            n_frames=row.n_frames,
            duration_s=row.duration_s,
            width=row.width,
            height=row.height,
        ),
        environment=EnvironmentOut(
            id=row.id, name=row.name, category=row.category, description=row.description
        ),
    )


def progress(session: Session, labeling: LabelingSession, settings: Settings) -> ProgressOut:
    """Where the session stands, reserving its next task if it needs one."""
    task = None
    if labeling.status is not SessionStatus.completed:
        held, n_done = assignment.hand_out(
            session, labeling, assignment.policy_of(settings), utcnow()
        )
        task = None if held is None else task_out(session, held, labeling.n_tasks)
    else:
        n_done = annotators.tasks_done(session, labeling)
    completed = labeling.status is SessionStatus.completed
    return ProgressOut(
        n_done=n_done,
        n_tasks=labeling.n_tasks,
        completed=completed,
        completion_code=labeling.completion_code if completed else None,
        completion_url=annotators.completion_url(settings.crowd_completion_url, labeling)
        if completed
        else None,
        task=task,
    )


def finish_early(session: Session, labeling: LabelingSession, settings: Settings) -> ProgressOut:
    """Complete the session now, before its last task, if no task can be given to it.

    Conflict while a task can be given (the session holds one, or one is free for
    it) and before its first label; AnnotatorBanned (a 403) for a banned annotator. A
    completed session answers its progress as it is.
    """
    if labeling.status is not SessionStatus.completed:
        now = utcnow()
        if assignment.next_assignment(session, labeling, assignment.policy_of(settings), now):
            raise Conflict(
                "a video is ready for this session: label it first; finishing early is "
                "only possible while no video can be given to you"
            )
        if annotators.tasks_done(session, labeling) == 0:
            raise Conflict("label at least one video before finishing")
        annotators.complete_session(session, labeling, now)
    return progress(session, labeling, settings)


def set_session_cookie(response: Response, token: str, settings: Settings) -> None:
    response.set_cookie(
        SESSION_COOKIE,
        token,
        max_age=7 * 24 * 3600,
        httponly=True,
        samesite="lax",
        secure=settings.secure_cookies,
    )


@router.post(
    "/sessions",
    status_code=status.HTTP_201_CREATED,
    response_model=SessionOut,
    responses=RATE_LIMIT_RESPONSES,
)
async def start_session(body: SessionStartIn, request: Request, settings: StartCallDep) -> Response:
    """Start a labeling session; the token also comes back as the ``planit_session`` cookie.

    Without a platform id the annotator is a new anonymous one. Platform ids hold at
    most 200 characters and no control character (a 422 otherwise). Without a
    ``Bearer`` header the request must be ``application/json`` (415) from this site
    (403): see :mod:`app.api.csrf`.
    """
    if not body.consent:
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            "consent: the annotator must agree to take part before a session starts",
        )
    params = body.model_dump(exclude={"consent"}, exclude_none=True)
    arrival = annotators.arrival_from_params(params, anonymous_id=annotators.new_anonymous_id())
    from_address = address_hash(settings, client_address(request))

    def start(session: Session) -> Response:
        labeling, token = annotators.start_session(
            session,
            arrival,
            n_tasks=settings.crowd_tasks_per_session,
            now=utcnow(),
            address_hash=from_address,
        )
        response = model_response(
            SessionOut(session_id=labeling.id, token=token, n_tasks=labeling.n_tasks),
            status.HTTP_201_CREATED,
        )
        set_session_cookie(response, token, settings)
        return response

    return await in_transaction(request, start)


@router.get(
    "/progress",
    response_model=ProgressOut,
    responses=RATE_LIMIT_RESPONSES,
)
async def get_progress(request: Request, call: HandoutCallDep) -> Response:
    """The session's progress and its current task (reserved now if it holds none).

    ``task`` is null when the session is complete or no video is available yet.
    A 403 (with a ``detail`` saying so) when an admin banned the annotator: they get no
    new task. A 429 with ``Retry-After`` over the hand-out rate limits, or when sessions
    from this client address already hold ``PLANIT_CROWD_MAX_RESERVATIONS_PER_ADDRESS``
    live reservations (a session that holds one gets it back regardless).
    """

    def hand_out(session: Session) -> Response:
        labeling = annotators.authenticate(session, call.token)
        return model_response(progress(session, labeling, call.settings))

    return await in_transaction(request, hand_out)


@router.post("/finish", dependencies=[HandoutLimit], responses=RATE_LIMIT_RESPONSES)
def finish_session(
    token: JsonPostTokenDep, session: SessionDep, settings: SettingsDep
) -> ProgressOut:
    """Finish the session before its last task, when no video can be given to it now.

    The answer is the completed progress with its completion code. A 409 while a
    task can be given (the progress then holds it) or before the first label; a 403
    when an admin banned the annotator; a 429 over the hand-out rate limits (the check
    runs the hand-out query).
    """
    return finish_early(session, annotators.authenticate(session, token), settings)
