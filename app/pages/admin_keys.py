"""``/admin/keys``: the research API's keys, as ``planit keys`` manages them (issue 13).

A new key is shown once, in the answer to the form that made it (never in a
redirect, a cookie or a log; that answer is ``Cache-Control: no-store``); only its
hash is stored. Revoking answers with a
303 back to the list (post, redirect, get).
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Form, Query, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse
from sqlalchemy.orm import Session

from app.api import admin_auth
from app.api.admin_auth import AdminDep, check_csrf
from app.api.deps import SessionDep, SettingsDep
from app.api.params import MAX_ROW_ID, RowIdPath
from app.services import api_keys
from app.services.api_keys import MAX_NAME_CHARS, CreatedKey
from app.services.errors import Conflict, Invalid, NotFound
from app.web import templates

router = APIRouter(prefix="/admin/keys", include_in_schema=False)

#: Highest per-key rate limit the form accepts, requests per minute.
MAX_FORM_RATE_LIMIT = 1_000_000


def _page(
    request: Request,
    session: Session,
    admin: admin_auth.AdminUser,
    default_limit: int,
    *,
    created: CreatedKey | None = None,
    error: str | None = None,
    revoked: int | None = None,
    status_code: int = status.HTTP_200_OK,
) -> HTMLResponse:
    return templates.TemplateResponse(
        request,
        "admin/keys.html",
        {
            "admin": admin,
            "csrf_token": admin_auth.csrf_token(request),
            "nav": "keys",
            "keys": api_keys.list_keys(session),
            "default_limit": default_limit,
            "max_name": MAX_NAME_CHARS,
            "max_limit": MAX_FORM_RATE_LIMIT,
            "created": created,
            "error": error,
            "revoked": revoked,
        },
        status_code=status_code,
    )


@router.get("", response_class=HTMLResponse)
def keys_page(
    request: Request,
    admin: AdminDep,
    session: SessionDep,
    settings: SettingsDep,
    revoked: Annotated[int | None, Query(ge=1, le=MAX_ROW_ID)] = None,
) -> HTMLResponse:
    return _page(request, session, admin, settings.api_key_rate_limit, revoked=revoked)


@router.post("", response_class=HTMLResponse, dependencies=[Depends(check_csrf)])
def create_key(
    request: Request,
    admin: AdminDep,
    session: SessionDep,
    settings: SettingsDep,
    name: Annotated[str, Form(max_length=MAX_NAME_CHARS)],
    rate_limit: Annotated[str, Form(max_length=12)] = "",
) -> HTMLResponse:
    """Make a key and show it, this once."""
    limit: int | None = None
    try:
        if rate_limit.strip():
            limit = int(rate_limit)
            if not 1 <= limit <= MAX_FORM_RATE_LIMIT:
                raise ValueError
        created = api_keys.create(session, name, rate_limit_per_minute=limit)
    except ValueError:
        return _page(
            request,
            session,
            admin,
            settings.api_key_rate_limit,
            error=f"the rate limit is a whole number from 1 to {MAX_FORM_RATE_LIMIT}",
            status_code=status.HTTP_422_UNPROCESSABLE_CONTENT,
        )
    except (Invalid, Conflict) as exc:
        code = 409 if isinstance(exc, Conflict) else status.HTTP_422_UNPROCESSABLE_CONTENT
        return _page(
            request, session, admin, settings.api_key_rate_limit, error=str(exc), status_code=code
        )
    response = _page(
        request,
        session,
        admin,
        settings.api_key_rate_limit,
        created=created,
        status_code=status.HTTP_201_CREATED,
    )
    # The only answer that holds the key: no cache, disk or back button keeps it.
    response.headers["Cache-Control"] = "no-store"
    return response


@router.post("/{key_id}/revoke", dependencies=[Depends(check_csrf)])
def revoke_key(key_id: RowIdPath, admin: AdminDep, session: SessionDep) -> RedirectResponse:
    """Revoke a key at once: it is refused from its next request on."""
    try:
        api_keys.revoke(session, str(key_id))
    except NotFound:
        return RedirectResponse("/admin/keys", status_code=status.HTTP_303_SEE_OTHER)
    return RedirectResponse(f"/admin/keys?revoked={key_id}", status_code=status.HTTP_303_SEE_OTHER)
