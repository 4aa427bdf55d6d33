"""Who may use ``/admin``: logged-in admins, and forms that carry their CSRF token.

Pages depend on ``AdminDep`` (the logged-in admin; an anonymous request is
redirected, 303, to ``/admin/login?next=…`` when it accepts HTML, and gets a 401
with the usual ``{"detail": …}`` body otherwise), and every state-changing form
route adds ``dependencies=[Depends(check_csrf)]``; templates put
``csrf_token(request)`` in a hidden ``csrf_token`` field. ``check_csrf`` checks
the session too, so a route guarded only by it still refuses anonymous callers
with the same redirect or 401 (never a 403 that would hide the login).

The session is a signed cookie (:mod:`app.services.admin_sessions`). It names
the admin; each request also checks that the admin still exists (the env admin:
that ``PLANIT_ADMIN_PASSWORD`` is still set; a named admin: that their row exists
and is not newer than the session, so removing someone ends their sessions).
See docs/admin.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Annotated
from urllib.parse import quote

import anyio
from fastapi import Depends, HTTPException, Request, status

from app.api.limits import limit_admin
from app.db import SessionFactory
from app.services import admins
from app.services.admin_sessions import (
    SESSION_COOKIE,
    AdminSession,
    session_csrf_token,
    tokens_match,
    verify_session,
)
from app.services.login_delay import LoginDelay
from app.settings import Settings

#: The form field, and the header for scripts, that carry the CSRF token.
CSRF_FIELD = "csrf_token"
CSRF_HEADER = "X-CSRF-Token"
LOGIN_PATH = "/admin/login"
#: Where a login without a (safe) ``next`` lands.
HOME_PATH = "/admin"
#: Clock skew allowed between the database's ``created_at`` and the session's issue time.
_CREATED_SLACK_S = 2.0


@dataclass(frozen=True)
class AdminUser:
    """A logged-in admin."""

    name: str


def _settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


def login_delay(request: Request) -> LoginDelay:
    """The app's failed-login delay (one per process), made on first use."""
    delay = getattr(request.app.state, "admin_login_delay", None)
    if not isinstance(delay, LoginDelay):
        delay = LoginDelay()
        request.app.state.admin_login_delay = delay
    return delay


def env_admin_hash(request: Request) -> str | None:
    """An Argon2 hash of ``PLANIT_ADMIN_PASSWORD`` (made once per app), or ``None`` if unset."""
    password = _settings(request).admin_password
    if password is None:
        return None
    cached = getattr(request.app.state, "admin_password_hash", None)
    if not isinstance(cached, str):
        cached = admins.hash_password(password.get_secret_value())
        request.app.state.admin_password_hash = cached
    return cached


def safe_next(target: str | None) -> str:
    """``target`` if it is a local path under ``/admin``, else ``/admin`` (no open redirect)."""
    if not target or len(target) > 2000 or not target.isascii() or not target.isprintable():
        return HOME_PATH
    # "//evil.example" and "/\\evil.example" are other hosts to a browser.
    if "\\" in target or target.startswith("//"):
        return HOME_PATH
    path = target.split("?", 1)[0].split("#", 1)[0]
    if path != HOME_PATH and not path.startswith(HOME_PATH + "/"):
        return HOME_PATH
    return target


def login_required(request: Request) -> HTTPException:
    """The refusal of an anonymous request: a 303 to the login page for browsers, else a 401."""
    if "text/html" in request.headers.get("accept", ""):
        # Only a GET can be repeated after the login; a refused post comes back to /admin.
        here = request.url.path + (f"?{request.url.query}" if request.url.query else "")
        target = safe_next(here) if request.method == "GET" else HOME_PATH
        return HTTPException(
            status.HTTP_303_SEE_OTHER,
            detail="log in first",
            headers={"Location": f"{LOGIN_PATH}?next={quote(target, safe='')}"},
        )
    return HTTPException(
        status.HTTP_401_UNAUTHORIZED,
        detail=f"this needs an admin session: log in at {LOGIN_PATH} (a cookie)",
    )


def _named_admin_current(factory: SessionFactory, session: AdminSession) -> bool:
    # Its own short read, outside ``db_slots``: the route may hold a slot already
    # (a task cannot take a second one), and admin traffic is a handful of requests.
    with factory() as db:
        admin = admins.find(db, session.name)
        return admin is not None and (
            admin.created_at.timestamp() <= session.issued_at + _CREATED_SLACK_S
        )


async def admin_session(request: Request) -> AdminSession:
    """The request's verified admin session; raises :func:`login_required`'s refusal otherwise."""
    cached = getattr(request.state, "admin_session", None)
    if isinstance(cached, AdminSession):
        return cached
    settings = _settings(request)
    session = verify_session(
        settings.resolved_secret_key(), request.cookies.get(SESSION_COOKIE), time.time()
    )
    if session is None:
        raise login_required(request)
    if session.name == admins.ENV_ADMIN_NAME:
        current = settings.admin_password is not None
    else:
        factory: SessionFactory = request.app.state.session_factory
        current = await anyio.to_thread.run_sync(_named_admin_current, factory, session)
    if not current:
        raise login_required(request)
    request.state.admin_session = session
    return session


async def require_admin(request: Request) -> AdminUser:
    """The logged-in admin of this request; redirect to the login page (or 401) otherwise;
    429 over :data:`app.api.limits.ADMIN_REQUESTS_PER_MINUTE`."""
    name = (await admin_session(request)).name
    limit_admin(request, name)
    return AdminUser(name)


def csrf_token(request: Request) -> str:
    """The CSRF token of this request's admin session, for a form's hidden field.

    Call it in a route that depends on ``AdminDep`` (which verified the session).
    """
    session = getattr(request.state, "admin_session", None)
    if not isinstance(session, AdminSession):
        raise RuntimeError("csrf_token() needs a route that depends on AdminDep")
    return session_csrf_token(session)


async def check_csrf(request: Request) -> None:
    """Refuse (403) a form post whose ``csrf_token`` field is not this session's.

    The token may come in the ``X-CSRF-Token`` header instead (scripts). A
    request without a session is refused as :func:`require_admin` refuses it.
    """
    session = await admin_session(request)
    presented = request.headers.get(CSRF_HEADER)
    if presented is None and request.headers.get("content-type", "").startswith(
        ("application/x-www-form-urlencoded", "multipart/form-data")
    ):
        field = (await request.form()).get(CSRF_FIELD)
        presented = field if isinstance(field, str) else None
    if not tokens_match(session_csrf_token(session), presented):
        raise HTTPException(
            status.HTTP_403_FORBIDDEN,
            detail="the form's CSRF token is missing or not this session's: reload the page",
        )


AdminDep = Annotated[AdminUser, Depends(require_admin)]
