"""``/admin/annotators``: who labels, how well, and banning (issue 13; docs/admin-pages.md).

The list and each annotator's page read :mod:`app.services.annotator_stats`; ban
and unban are CSRF-checked form posts answered with a 303 back to where the
admin was and a one-shot flash message (the jobs pages' cookie).
"""

from __future__ import annotations

from typing import Annotated
from urllib.parse import unquote, urlencode

from fastapi import APIRouter, Depends, Query, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse

from app.api import admin_auth
from app.api.admin_auth import AdminDep, check_csrf
from app.api.deps import SessionDep, SettingsDep
from app.api.params import RowIdPath
from app.pages.admin import FLASH_COOKIE, MAX_PAGE, set_flash
from app.services import annotator_stats
from app.services.annotator_stats import BanFilter, SortKey
from app.services.errors import Conflict
from app.settings import Settings
from app.web import templates

router = APIRouter(prefix="/admin/annotators", include_in_schema=False)

ANNOTATORS_PER_PAGE = 50
#: Submissions listed on an annotator's page, newest first.
RECENT_SUBMISSIONS = 50

ShowQuery = Annotated[BanFilter, Query()]
SortQuery = Annotated[SortKey, Query()]
PageQuery = Annotated[int, Query(ge=1, le=MAX_PAGE)]
#: Where a ban or unban returns to: the list or the annotator's page as the admin saw it.
BackQuery = Annotated[str | None, Query(max_length=300)]


@router.get("", response_class=HTMLResponse)
def annotators_page(
    request: Request,
    admin: AdminDep,
    session: SessionDep,
    show: ShowQuery = BanFilter.all,
    sort: SortQuery = SortKey.labels,
    page: PageQuery = 1,
) -> HTMLResponse:
    """Every annotator's stats, filtered (all, banned, active), sorted, paginated."""
    listing = annotator_stats.list_annotators(
        session, ban=show, sort=sort, page=page, per_page=ANNOTATORS_PER_PAGE
    )
    filters = {"show": show.value, "sort": sort.value}
    here = "/admin/annotators?" + urlencode({**filters, **({"page": page} if page > 1 else {})})
    return _render(
        request,
        "admin/annotators.html",
        admin,
        listing=listing,
        show=show,
        sort=sort,
        shows=list(BanFilter),
        sorts=list(SortKey),
        query=lambda **extra: urlencode({**filters, **extra}),
        here=here,
    )


@router.get("/{annotator_id}", response_class=HTMLResponse)
def annotator_page(
    request: Request, annotator_id: RowIdPath, admin: AdminDep, session: SessionDep
) -> HTMLResponse:
    """One annotator's stats and their newest submissions; 404 if there is none."""
    stats = annotator_stats.annotator_stats(session, annotator_id)
    return _render(
        request,
        "admin/annotator.html",
        admin,
        a=stats,
        submissions=annotator_stats.recent_submissions(
            session, annotator_id, limit=RECENT_SUBMISSIONS
        ),
        here=f"/admin/annotators/{annotator_id}",
    )


@router.post("/{annotator_id}/ban", dependencies=[Depends(check_csrf)])
def ban_annotator(
    annotator_id: RowIdPath,
    admin: AdminDep,
    session: SessionDep,
    settings: SettingsDep,
    back: BackQuery = None,
) -> RedirectResponse:
    """Ban: no new tasks, live reservations expired, labels left out of the next learning run
    (kept). 404 unknown; already banned: back with a message saying so."""
    try:
        annotator = annotator_stats.ban(session, annotator_id, by=admin.name)
    except Conflict as exc:
        return _back(back, str(exc), settings)
    return _back(
        back,
        f"Annotator {annotator.id} ({annotator.source.value}:{annotator.external_id}) banned "
        f"by {admin.name}: no new tasks, and their labels are left out of the next model version.",
        settings,
    )


@router.post("/{annotator_id}/unban", dependencies=[Depends(check_csrf)])
def unban_annotator(
    annotator_id: RowIdPath,
    admin: AdminDep,
    session: SessionDep,
    settings: SettingsDep,
    back: BackQuery = None,
) -> RedirectResponse:
    """Lift a ban: tasks again, labels learnt from the next learning run on. 404 unknown."""
    try:
        annotator = annotator_stats.unban(session, annotator_id)
    except Conflict as exc:
        return _back(back, str(exc), settings)
    return _back(
        back,
        f"Annotator {annotator.id} ({annotator.source.value}:{annotator.external_id}) unbanned: "
        "their labels count again from the next model version.",
        settings,
    )


def _render(
    request: Request, template: str, admin: admin_auth.AdminUser, **values: object
) -> HTMLResponse:
    flash = request.cookies.get(FLASH_COOKIE)
    response = templates.TemplateResponse(
        request,
        template,
        {
            "admin": admin,
            "csrf_token": admin_auth.csrf_token(request),
            "nav": "annotators",
            "flash": unquote(flash)[:500] if flash else None,
            **values,
        },
    )
    if flash:
        response.delete_cookie(FLASH_COOKIE, path="/admin")
    return response


def _back(back: str | None, message: str, settings: Settings) -> RedirectResponse:
    # Only a page of ours: an open redirect would let a link send the admin anywhere.
    ours = back and back.startswith("/admin/annotators") and "//" not in back and "\\" not in back
    response = RedirectResponse(
        back if ours and back else "/admin/annotators", status_code=status.HTTP_303_SEE_OTHER
    )
    set_flash(response, message, settings)
    return response
