"""The crowd's rate limits, and what "the client address" is for every limit.

One place decides (docs/crowd.md "Rate limits and the reservation cap"):

- **The client address** is ``request.client.host``: the TCP peer, or, when the
  peer is a proxy uvicorn trusts (``planit serve`` runs with ``--proxy-headers``;
  uvicorn trusts ``X-Forwarded-For`` from ``FORWARDED_ALLOW_IPS``, 127.0.0.1 by
  default), the address the proxy names. A header from an untrusted peer is
  ignored, so a client cannot pick its own address.
- **Session starts** (``POST /crowd/start``, ``POST /api/v1/crowd/sessions``):
  ``PLANIT_CROWD_STARTS_PER_MINUTE`` per address.
- **Hand-outs** (``GET /api/v1/crowd/progress``, ``GET /crowd/task``):
  ``PLANIT_CROWD_HANDOUTS_PER_MINUTE`` per labeling session;
  **submissions** (``POST /api/v1/labels``): ``PLANIT_CROWD_SUBMISSIONS_PER_MINUTE``
  per session; both together ``PLANIT_CROWD_ADDRESS_REQUESTS_PER_MINUTE`` per
  address. A session is its token (a hash of it), whether or not it is valid.
- **The crowd's other routes**: ``POST /api/v1/crowd/finish`` and ``POST /crowd/finish``
  run the hand-out query, so they take the hand-out limits; the pages ``GET /crowd`` and
  ``GET /crowd/done`` take a token of the address's crowd bucket.
- **Public pages** (``GET /models``, ``GET /models/heatcloud``) share the anonymous
  research API's bucket per address (``PLANIT_API_ANONYMOUS_RATE_LIMIT``): they show
  what its reads serve.
- **The admin's login** (``GET`` and ``POST /admin/login``):
  :data:`ADMIN_LOGIN_REQUESTS_PER_MINUTE` per address, besides the delay after failed
  logins; **a logged-in admin**: :data:`ADMIN_REQUESTS_PER_MINUTE` per admin, on every
  other ``/admin`` route, ``POST /admin/logout`` included
  (:func:`app.api.admin_auth.require_admin`).
- Not limited: ``/healthz``, ``/readyz`` (an orchestrator polls them; ``/readyz`` is one
  ``SELECT 1``), ``/docs``, ``/redoc``, ``/openapi.json``, ``/`` (a redirect),
  ``/explore`` (no database; its plans are limited) and the files under ``/static`` and
  ``/media`` (a room's cost map drawn on its first request is limited in
  :func:`app.api.heatmaps.room_cost_map`). ``tests/test_page_limits.py`` fails on
  a route that is neither limited nor listed there.
- ``PLANIT_RATE_LIMITS=off`` turns these, the research API's limits
  (:mod:`app.api.auth`) and the per-address reservation cap
  (:func:`app.services.assignment.check_address_cap`) off.

Over a limit a route raises :class:`app.services.errors.RateLimited`, which
:mod:`app.api.errors` answers with 429 and ``Retry-After``: JSON under
``/api/``, a page elsewhere. The buckets are :mod:`app.ratelimit`'s, per process.
"""

from __future__ import annotations

import hashlib
import hmac

from fastapi import Depends, Request

from app.api.deps import SESSION_COOKIE
from app.ratelimit import RateLimiter
from app.services.errors import RateLimited
from app.settings import Settings


def client_address(request: Request) -> str:
    """The client's address as the server sees it (see the module docstring)."""
    return request.client.host if request.client else "unknown"


def address_hash(settings: Settings, address: str) -> str:
    """HMAC-SHA256 of ``address`` keyed by the secret key, hex: stored instead of the address."""
    key = settings.resolved_secret_key().encode()
    return hmac.new(key, address.encode(), hashlib.sha256).hexdigest()


def limit(request: Request, bucket: str, per_minute: int, what: str) -> None:
    """Take a token from ``bucket``; :class:`RateLimited` when there is none.

    Nothing is counted while ``PLANIT_RATE_LIMITS`` is off.
    """
    settings: Settings = request.app.state.settings
    if not settings.rate_limits:
        return
    limiter: RateLimiter = request.app.state.rate_limiter
    decision = limiter.hit(bucket, per_minute)
    if not decision.allowed:
        raise RateLimited(
            f"rate limit of {per_minute} {what} per minute exceeded; "
            f"retry in {decision.retry_after_s} s",
            retry_after_s=decision.retry_after_s,
        )


def _session_key(request: Request) -> str:
    # The same token as app.api.deps.session_token reads, hashed so no bucket name holds it.
    scheme, _, credentials = request.headers.get("authorization", "").partition(" ")
    token = credentials.strip() if scheme.lower() == "bearer" and credentials.strip() else None
    token = token or request.cookies.get(SESSION_COOKIE) or ""
    return hashlib.sha256(token.encode()).hexdigest()[:32]


async def limit_starts(request: Request) -> None:
    """Session starts per client address."""
    settings: Settings = request.app.state.settings
    limit(
        request,
        f"crowd-start:{client_address(request)}",
        settings.crowd_starts_per_minute,
        "session starts from one address",
    )


def _per_session_and_address(request: Request, kind: str, per_minute: int, what: str) -> None:
    """One token from the labeling session's ``kind`` bucket, and one from the address's
    bucket of crowd requests (hand-outs and submissions together)."""
    settings: Settings = request.app.state.settings
    limit(request, f"crowd-{kind}:{_session_key(request)}", per_minute, what)
    limit(
        request,
        f"crowd-address:{client_address(request)}",
        settings.crowd_address_requests_per_minute,
        "crowd requests from one address",
    )


async def limit_handouts(request: Request) -> None:
    """Task hand-outs per labeling session, and crowd requests per client address."""
    settings: Settings = request.app.state.settings
    _per_session_and_address(
        request, "handout", settings.crowd_handouts_per_minute, "task requests of one session"
    )


async def limit_submissions(request: Request) -> None:
    """Label submissions per labeling session, and crowd requests per client address."""
    settings: Settings = request.app.state.settings
    _per_session_and_address(
        request,
        "submit",
        settings.crowd_submissions_per_minute,
        "label submissions of one session",
    )


#: Requests per minute to the admin's login page and form from one address: a person
#: needs a few; the failed-login delay (:mod:`app.services.login_delay`) slows guessing.
ADMIN_LOGIN_REQUESTS_PER_MINUTE = 30
#: Requests per minute of one logged-in admin: pages, pictures and forms together.
ADMIN_REQUESTS_PER_MINUTE = 600


async def limit_crowd_pages(request: Request) -> None:
    """A crowd page (entry, done): a token of the address's crowd bucket."""
    settings: Settings = request.app.state.settings
    limit(
        request,
        f"crowd-address:{client_address(request)}",
        settings.crowd_address_requests_per_minute,
        "crowd requests from one address",
    )


async def limit_public_pages(request: Request) -> None:
    """A public page that reads what the research API serves: the anonymous reads' bucket."""
    settings: Settings = request.app.state.settings
    limit(
        request,
        f"ip:{client_address(request)}",
        settings.api_anonymous_rate_limit,
        "requests from one address",
    )


async def limit_admin_login(request: Request) -> None:
    """The admin's login page and form, per client address."""
    limit(
        request,
        f"admin-login:{client_address(request)}",
        ADMIN_LOGIN_REQUESTS_PER_MINUTE,
        "login requests from one address",
    )


def limit_admin(request: Request, name: str) -> None:
    """One request of the logged-in admin ``name``."""
    limit(request, f"admin:{name}", ADMIN_REQUESTS_PER_MINUTE, "requests of one admin")


StartLimit = Depends(limit_starts)
HandoutLimit = Depends(limit_handouts)
CrowdPageLimit = Depends(limit_crowd_pages)
PublicPageLimit = Depends(limit_public_pages)
AdminLoginLimit = Depends(limit_admin_login)

_ERROR_SCHEMA = {
    "type": "object",
    "properties": {"detail": {"type": "string"}},
    "required": ["detail"],
}

#: OpenAPI ``responses`` of a crowd route with a rate limit.
RATE_LIMIT_RESPONSES: dict[int | str, dict[str, object]] = {
    429: {
        "description": "Over a rate limit (or, for a hand-out, the per-address reservation "
        "cap); retry after `Retry-After` seconds.",
        "content": {
            "application/json": {
                "schema": _ERROR_SCHEMA,
                "example": {
                    "detail": "rate limit of 30 session starts from one address per minute "
                    "exceeded; retry in 2 s"
                },
            }
        },
        "headers": {"Retry-After": {"schema": {"type": "integer"}, "example": 2}},
    },
}
