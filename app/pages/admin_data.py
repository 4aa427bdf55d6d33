"""``/admin/data``: start generation, sampling, rendering, learning, import and export as jobs.

Every route needs a logged-in admin (``AdminDep``). Each form is a CSRF-checked
post that queues work for the workers and answers 303 back to the page with a
one-shot flash (the jobs page's cookie); a refusal (rooms of that seed already
stored, a folder outside ``PLANIT_DATASETS_DIR``, a singleton already queued)
is the page again with the reason and a 409 or 422. The page polls
``/admin/data/progress.json`` while any of its jobs is queued or running.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated
from urllib.parse import unquote

from fastapi import APIRouter, Depends, Form, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse, Response, StreamingResponse
from sqlalchemy.orm import Session

from app.api import admin_auth
from app.api.admin_auth import AdminDep, check_csrf
from app.api.deps import SessionDep, SettingsDep
from app.api.exports import NDJSON
from app.api.params import MAX_ROW_ID
from app.db import SessionFactory
from app.pages.admin import FLASH_COOKIE, set_flash
from app.schemas.admin_data import DataProgressOut
from app.services import admin_data, exports
from app.services.data_jobs import MAX_FOLDER_CHARS
from app.services.errors import Conflict, ServiceError
from app.services.job_payloads import MAX_PER_ENV, MAX_ROOMS
from app.settings import Settings
from app.web import templates

router = APIRouter(prefix="/admin/data", include_in_schema=False)

# The jobs' own bounds (app.services.job_payloads): a form asks for no more than a job may.
Rooms = Annotated[int, Form(ge=0, le=MAX_ROOMS)]
Seed = Annotated[int, Form(ge=0, le=MAX_ROW_ID)]
PerEnv = Annotated[int, Form(ge=1, le=MAX_PER_ENV)]
Folder = Annotated[str, Form(min_length=1, max_length=MAX_FOLDER_CHARS)]


class ExportFile(StrEnum):
    """The streamed JSON Lines exports (``/api/v1/export/*.jsonl``)."""

    environments = "environments.jsonl"
    trajectories = "trajectories.jsonl"
    labels = "labels.jsonl"


def _page(
    request: Request,
    session: Session,
    settings: Settings,
    admin: admin_auth.AdminUser,
    *,
    error: str | None = None,
    status_code: int = status.HTTP_200_OK,
    flash: str | None = None,
) -> HTMLResponse:
    return templates.TemplateResponse(
        request,
        "admin/data.html",
        {
            "admin": admin,
            "csrf_token": admin_auth.csrf_token(request),
            "nav": "data",
            "data": admin_data.progress(session),
            "datasets_dir": settings.datasets_dir.resolve(),
            "folders": admin_data.dataset_folders(settings),
            "exports": list(ExportFile),
            "limits": {"rooms": MAX_ROOMS, "seed": MAX_ROW_ID, "per_env": MAX_PER_ENV},
            "max_folder": MAX_FOLDER_CHARS,
            "error": error,
            "flash": flash,
        },
        status_code=status_code,
    )


@router.get("", response_class=HTMLResponse)
def data_page(
    request: Request, admin: AdminDep, session: SessionDep, settings: SettingsDep
) -> HTMLResponse:
    """The forms, the counts, the recent data jobs with their progress."""
    flash = request.cookies.get(FLASH_COOKIE)
    response = _page(
        request, session, settings, admin, flash=unquote(flash)[:500] if flash else None
    )
    if flash:
        response.delete_cookie(FLASH_COOKIE, path="/admin")
    return response


@router.get("/progress.json")
def data_progress(admin: AdminDep, session: SessionDep) -> DataProgressOut:
    """The data page's counts and jobs; the page polls it while work is active."""
    return admin_data.progress(session)


def _done(message: str, settings: Settings) -> RedirectResponse:
    response = RedirectResponse("/admin/data", status_code=status.HTTP_303_SEE_OTHER)
    set_flash(response, message, settings)
    return response


def _refused(
    request: Request,
    session: Session,
    settings: Settings,
    admin: admin_auth.AdminUser,
    exc: ServiceError,
) -> HTMLResponse:
    # Nothing was queued; the request's transaction commits nothing of ours.
    session.rollback()
    code = status.HTTP_409_CONFLICT if isinstance(exc, Conflict) else 422
    return _page(request, session, settings, admin, error=str(exc), status_code=code)


@router.post("/generate", response_class=HTMLResponse, dependencies=[Depends(check_csrf)])
def generate(
    request: Request,
    admin: AdminDep,
    session: SessionDep,
    settings: SettingsDep,
    bedrooms: Rooms,
    living_rooms: Rooms,
    seed: Seed,
) -> Response:
    """Queue ``generate_rooms``; 409 when rooms of that seed are already stored."""
    try:
        job_id = admin_data.start_generate(session, bedrooms, living_rooms, seed)
    except ServiceError as exc:
        return _refused(request, session, settings, admin, exc)
    return _done(
        f"Job {job_id} generates {bedrooms} bedrooms and {living_rooms} living rooms "
        f"(seed {seed}).",
        settings,
    )


@router.post("/sample", response_class=HTMLResponse, dependencies=[Depends(check_csrf)])
def sample(
    request: Request,
    admin: AdminDep,
    session: SessionDep,
    settings: SettingsDep,
    per_env: PerEnv,
    seed: Seed,
) -> Response:
    """Queue ``sample_trajectories`` for the rooms without any; 409 when there are none."""
    try:
        job_id = admin_data.start_sample(session, per_env, seed)
    except ServiceError as exc:
        return _refused(request, session, settings, admin, exc)
    return _done(f"Job {job_id} samples {per_env} trajectories per room (seed {seed}).", settings)


@router.post("/render", dependencies=[Depends(check_csrf)])
def render(admin: AdminDep, session: SessionDep, settings: SettingsDep) -> RedirectResponse:
    """Queue a ``render_video`` job for every trajectory without a video."""
    queued, missing = admin_data.start_renders(session)
    if not missing:
        return _done("Every trajectory already has a video.", settings)
    return _done(
        f"Queued {queued} render_video jobs ({missing - queued} of the {missing} "
        "trajectories without a video were already queued or running).",
        settings,
    )


@router.post("/learn", response_class=HTMLResponse, dependencies=[Depends(check_csrf)])
def learn(
    request: Request, admin: AdminDep, session: SessionDep, settings: SettingsDep
) -> Response:
    """Queue a ``learn`` job now; 409 when one is already queued or running."""
    try:
        job_id = admin_data.start_learn(session)
    except ServiceError as exc:
        return _refused(request, session, settings, admin, exc)
    return _done(f"Job {job_id} learns a new model version from every label.", settings)


@router.post("/import", response_class=HTMLResponse, dependencies=[Depends(check_csrf)])
def import_dataset(
    request: Request, admin: AdminDep, session: SessionDep, settings: SettingsDep, path: Folder
) -> Response:
    """Queue ``import_dataset`` of a folder in the datasets folder; 422 for any other path."""
    try:
        job_id, relative = admin_data.start_import(session, settings, path)
    except ServiceError as exc:
        return _refused(request, session, settings, admin, exc)
    return _done(f"Job {job_id} imports the dataset in {relative}.", settings)


@router.post("/export", response_class=HTMLResponse, dependencies=[Depends(check_csrf)])
def export_dataset(
    request: Request, admin: AdminDep, session: SessionDep, settings: SettingsDep, path: Folder
) -> Response:
    """Queue ``export_dataset`` into a folder in the datasets folder; 422 for any other path."""
    try:
        job_id, relative = admin_data.start_export(session, settings, path)
    except ServiceError as exc:
        return _refused(request, session, settings, admin, exc)
    return _done(f"Job {job_id} exports the dataset to {relative}.", settings)


@router.get("/download/{name}", response_class=StreamingResponse)
def download(name: ExportFile, request: Request, admin: AdminDep) -> StreamingResponse:
    """The same stream as ``/api/v1/export/NAME`` (which needs an API key), for the admin."""
    factory: SessionFactory = request.app.state.session_factory
    return StreamingResponse(
        exports.STREAMS[name.value](factory),
        media_type=NDJSON,
        headers={"Content-Disposition": f'attachment; filename="{name.value}"'},
    )
