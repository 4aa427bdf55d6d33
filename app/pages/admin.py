"""``/admin``: the operators' overview and jobs pages (issue 13; docs/admin-pages.md).

Every route needs a logged-in admin (``AdminDep``, app.api.admin_auth); the two
actions are form posts checked for the session's CSRF token, answered with a
303 back to the jobs list and a one-shot flash message.
"""

from __future__ import annotations

from typing import Annotated
from urllib.parse import quote, unquote, urlencode

from fastapi import APIRouter, Depends, Query, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from pydantic import BeforeValidator, StringConstraints

from app.api import admin_auth
from app.api.admin_auth import AdminDep, check_csrf
from app.api.deps import SessionDep, SettingsDep
from app.api.models import version_out
from app.api.params import RowIdPath
from app.models import JobStatus
from app.schemas.admin import OverviewOut
from app.services import admin_overview, jobs
from app.services.learning import current_version
from app.settings import Settings
from app.web import templates

router = APIRouter(prefix="/admin", include_in_schema=False)

#: One-shot message shown by the next page (set by every form's redirect, :func:`set_flash`).
FLASH_COOKIE = "planit_admin_flash"
JOBS_PER_PAGE = 50
MAX_PAGE = 100_000


def _blank_is_none(value: object) -> object:
    # The filter form's "any" option sends an empty value: no filter, not a 422.
    return None if value == "" else value


#: A kind filter: the shape of the job kinds (app.services.jobs.JOB_SPECS).
KindQuery = Annotated[
    Annotated[str, StringConstraints(min_length=1, max_length=64, pattern=r"^[a-z0-9_]+$")] | None,
    BeforeValidator(_blank_is_none),
    Query(),
]
StatusQuery = Annotated[JobStatus | None, BeforeValidator(_blank_is_none), Query(alias="status")]
PageQuery = Annotated[int, Query(ge=1, le=MAX_PAGE)]
#: Where a retry or cancel returns to: the list as the admin was looking at it.
BackQuery = Annotated[str | None, Query(max_length=300)]


def _context(request: Request, admin: admin_auth.AdminUser, **values: object) -> dict[str, object]:
    # The module attribute, not an imported name: tests replace it until the
    # login helper's implementation lands (see tests/test_admin_pages.py).
    return {"admin": admin, "csrf_token": admin_auth.csrf_token(request), **values}


@router.get("", response_class=HTMLResponse)
def overview_page(request: Request, admin: AdminDep, session: SessionDep) -> HTMLResponse:
    """Counts, two charts drawn by static/admin.js, and the current model's heatmaps."""
    version = current_version(session)
    model = None if version is None else version_out(session, version)
    return templates.TemplateResponse(
        request,
        "admin/overview.html",
        _context(
            request, admin, nav="overview", counts=admin_overview.overview(session), model=model
        ),
    )


@router.get("/overview.json")
def overview_json(admin: AdminDep, session: SessionDep) -> OverviewOut:
    """What the overview counts, and its charts' data; the page polls it."""
    return admin_overview.overview(session)


@router.get("/jobs", response_class=HTMLResponse)
def jobs_page(
    request: Request,
    admin: AdminDep,
    session: SessionDep,
    status_filter: StatusQuery = None,
    kind: KindQuery = None,
    page: PageQuery = 1,
) -> HTMLResponse:
    """The jobs, newest first, filtered by status and kind, ``JOBS_PER_PAGE`` a page."""
    listing = admin_overview.list_jobs(
        session, status=status_filter, kind=kind, page=page, per_page=JOBS_PER_PAGE
    )
    filters = {k: v for k, v in (("status", status_filter), ("kind", kind)) if v is not None}
    flash = request.cookies.get(FLASH_COOKIE)
    response = templates.TemplateResponse(
        request,
        "admin/jobs.html",
        _context(
            request,
            admin,
            nav="jobs",
            listing=listing,
            status_filter=status_filter,
            kind=kind,
            statuses=list(JobStatus),
            kinds=admin_overview.job_kinds(session),
            counts=jobs.count_by_status(session),
            query=lambda **extra: urlencode({**filters, **extra}),
            here=_jobs_url(filters, page),
            flash=unquote(flash)[:500] if flash else None,
            cancelled_prefix=jobs.CANCELLED_PREFIX,
        ),
    )
    if flash:
        response.delete_cookie(FLASH_COOKIE, path="/admin")
    return response


@router.post("/jobs/{job_id}/retry", dependencies=[Depends(check_csrf)])
def retry_job(
    job_id: RowIdPath,
    admin: AdminDep,
    session: SessionDep,
    settings: SettingsDep,
    back: BackQuery = None,
) -> RedirectResponse:
    """A failed or cancelled job back to queued, attempts reset; 404 unknown, 409 not failed."""
    job = jobs.retry(session, job_id)
    return _back(back, f"Job {job.id} ({job.kind}) queued again by {admin.name}.", settings)


@router.post("/jobs/{job_id}/cancel", dependencies=[Depends(check_csrf)])
def cancel_job(
    job_id: RowIdPath,
    admin: AdminDep,
    session: SessionDep,
    settings: SettingsDep,
    back: BackQuery = None,
) -> RedirectResponse:
    """A queued job failed with the error "cancelled by NAME"; 404 unknown, 409 not queued."""
    job = jobs.cancel(session, job_id, by=admin.name)
    return _back(back, f"Job {job.id} ({job.kind}) cancelled.", settings)


def _jobs_url(filters: dict[str, str], page: int) -> str:
    query = urlencode({**filters, **({"page": page} if page > 1 else {})})
    return "/admin/jobs" + (f"?{query}" if query else "")


def set_flash(response: Response, message: str, settings: Settings) -> Response:
    """Leave ``message`` for the next page: a one-minute cookie, ``HttpOnly``, ``SameSite=Strict``,
    and ``Secure`` when the site is https, like the session's."""
    response.set_cookie(
        FLASH_COOKIE,
        quote(message),
        max_age=60,
        path="/admin",
        httponly=True,
        samesite="strict",
        secure=settings.secure_cookies,
    )
    return response


def _back(back: str | None, message: str, settings: Settings) -> RedirectResponse:
    # Only a jobs-list URL of ours: an open redirect would let a link send the admin anywhere.
    target = back if back and back.startswith("/admin/jobs") and "//" not in back else "/admin/jobs"
    response = RedirectResponse(target, status_code=status.HTTP_303_SEE_OTHER)
    set_flash(response, message, settings)
    return response
