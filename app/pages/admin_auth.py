"""``/admin/login`` and ``/admin/logout``: the admin dashboard's sessions (docs/admin.md).

The login form is protected against CSRF (login CSRF: another site logging the
browser in as the attacker) by a pre-session cookie: ``GET /admin/login`` sets a
random nonce in an ``HttpOnly`` cookie scoped to ``/admin/login`` and puts an
HMAC of it in the form; the post must carry both. A wrong name or password, or
too many of them (:mod:`app.services.login_delay`), shows the form again.
"""

from __future__ import annotations

import math
import re
import time
from functools import partial
from typing import Annotated

import anyio
from fastapi import APIRouter, Depends, Form, Query, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from pydantic import BaseModel, Field
from sqlalchemy.orm import Session

from app.api.admin_auth import (
    HOME_PATH,
    LOGIN_PATH,
    check_csrf,
    env_admin_hash,
    login_delay,
    require_admin,
    safe_next,
)
from app.api.deps import SettingsDep, cpu_slots, in_transaction
from app.api.limits import AdminLoginLimit
from app.services import admins
from app.services.admin_sessions import (
    LOGIN_COOKIE,
    LOGIN_FORM_TTL_S,
    SESSION_COOKIE,
    SESSION_TTL_S,
    issue_login_nonce,
    issue_session,
    login_csrf_token,
    tokens_match,
)
from app.settings import Settings
from app.web import templates

router = APIRouter(include_in_schema=False)

_NONCE = re.compile(r"[0-9a-f]{32}")

#: Password checks one server process runs at once (app.api.deps.CPU_SLOTS): each is an
#: Argon2 verification of 64 MiB, and none holds a database slot while it runs.
PasswordSlotsDep = Annotated[anyio.CapacityLimiter, Depends(cpu_slots("password_slots"))]


class LoginForm(BaseModel):
    """The login form's fields (bounded: the password is hashed, which is the cost)."""

    # Empty fields are a wrong login (the form again, 401), not a 422 page.
    name: str = Field("", max_length=admins.MAX_NAME_CHARS, examples=["ada"])
    password: str = Field("", max_length=admins.MAX_PASSWORD_CHARS, examples=["a long passphrase"])
    next: str = Field("", max_length=2000, examples=["/admin/jobs"])
    csrf_token: str = Field("", max_length=200)


def _login_page(
    request: Request,
    settings: Settings,
    *,
    target: str,
    name: str = "",
    error: str | None = None,
    status_code: int = status.HTTP_200_OK,
) -> HTMLResponse:
    nonce = request.cookies.get(LOGIN_COOKIE, "")
    if not _NONCE.fullmatch(nonce):
        nonce = issue_login_nonce()
    response = templates.TemplateResponse(
        request,
        "admin/login.html",
        {
            "csrf_token": login_csrf_token(settings.resolved_secret_key(), nonce),
            "next": safe_next(target),
            "name": name,
            "error": error,
        },
        status_code=status_code,
        headers={"Cache-Control": "no-store"},
    )
    response.set_cookie(
        LOGIN_COOKIE,
        nonce,
        max_age=LOGIN_FORM_TTL_S,
        path=LOGIN_PATH,
        httponly=True,
        samesite="lax",
        secure=settings.secure_cookies,
    )
    return response


@router.get("/admin/login", response_class=HTMLResponse, dependencies=[AdminLoginLimit])
def login_page(
    request: Request,
    settings: SettingsDep,
    next: Annotated[str, Query(max_length=2000)] = "",
) -> HTMLResponse:
    return _login_page(request, settings, target=next)


def _stored_hash(db: Session, name: str) -> str | None:
    admin = admins.find(db, name)
    return None if admin is None else admin.password_hash


async def _password_is_right(
    request: Request, name: str, password: str, slots: anyio.CapacityLimiter
) -> bool:
    """Whether ``password`` is ``name``'s: the stored hash read in a short transaction
    (which takes a database slot like any request's), then one Argon2 verification in
    ``slots`` with no database session open (also for a name no admin has, and for
    ``admin`` without ``PLANIT_ADMIN_PASSWORD``: the same work, so the time a refusal
    takes does not say who exists)."""
    is_env_admin = name == admins.ENV_ADMIN_NAME
    stored = (
        None if is_env_admin else await in_transaction(request, partial(_stored_hash, name=name))
    )

    def check() -> bool:
        password_hash = env_admin_hash(request) if is_env_admin else stored
        right = admins.password_matches(password_hash or admins.dummy_hash(), password)
        return right and password_hash is not None

    return await anyio.to_thread.run_sync(check, limiter=slots)


@router.post("/admin/login", response_class=HTMLResponse, dependencies=[AdminLoginLimit])
async def login(
    request: Request,
    form: Annotated[LoginForm, Form()],
    settings: SettingsDep,
    slots: PasswordSlotsDep,
) -> Response:
    nonce = request.cookies.get(LOGIN_COOKIE, "")
    secret = settings.resolved_secret_key()
    if not _NONCE.fullmatch(nonce) or not tokens_match(
        login_csrf_token(secret, nonce), form.csrf_token
    ):
        return _login_page(
            request,
            settings,
            target=form.next,
            name=form.name,
            error="The form had expired. Please log in again.",
            status_code=status.HTTP_403_FORBIDDEN,
        )
    name = form.name.strip()
    client = request.client.host if request.client else "unknown"
    keys = (f"address:{client}", f"name:{name}")
    delay = login_delay(request)
    wait = delay.attempt(keys)  # counted as failed from here until it succeeds
    if wait > 0:
        seconds = math.ceil(wait)
        response = _login_page(
            request,
            settings,
            target=form.next,
            name=name,
            error=f"Too many failed logins. Try again in {seconds} s.",
            status_code=status.HTTP_429_TOO_MANY_REQUESTS,
        )
        response.headers["Retry-After"] = str(seconds)
        return response
    ok = await _password_is_right(request, name, form.password, slots)
    if not ok:
        return _login_page(
            request,
            settings,
            target=form.next,
            name=name,
            error="Wrong name or password.",
            status_code=status.HTTP_401_UNAUTHORIZED,
        )
    delay.succeeded(keys)
    redirect = RedirectResponse(safe_next(form.next), status_code=status.HTTP_303_SEE_OTHER)
    redirect.set_cookie(
        SESSION_COOKIE,
        issue_session(secret, name, time.time()),
        max_age=SESSION_TTL_S,
        path=HOME_PATH,
        httponly=True,
        samesite="lax",
        secure=settings.secure_cookies,
    )
    redirect.delete_cookie(LOGIN_COOKIE, path=LOGIN_PATH)
    return redirect


@router.post("/admin/logout", dependencies=[Depends(require_admin), Depends(check_csrf)])
def logout(settings: SettingsDep) -> RedirectResponse:
    """End the session: the admin's own bucket, not the login's, so others at the same
    address cannot keep an admin from logging out."""
    response = RedirectResponse(LOGIN_PATH, status_code=status.HTTP_303_SEE_OTHER)
    response.delete_cookie(
        SESSION_COOKIE,
        path=HOME_PATH,
        httponly=True,
        samesite="lax",
        secure=settings.secure_cookies,
    )
    return response
