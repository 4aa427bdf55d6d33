"""Who may call the research API: API keys, open reads and rate limits.

Routes depend on ``ReadAccess`` (a read: open by default, a key optional) or
``KeyRequired`` (planning, exports and other heavy calls: 401 without a valid
key). Both apply the caller's rate limit (429 with ``Retry-After``).

- The key goes in ``Authorization: Bearer KEY``. A key that is sent must be
  valid, even where none is needed: a client that sends one wants to hear that
  it is wrong (revoked, mistyped) rather than be served as anonymous.
- ``PLANIT_API_READS_OPEN=false`` makes every ``ReadAccess`` route need a key.
- A key holder is limited per key (the key's own limit, else
  ``PLANIT_API_KEY_RATE_LIMIT``); an anonymous reader per client address
  (``PLANIT_API_ANONYMOUS_RATE_LIMIT``). See :mod:`app.ratelimit`; the address
  is :func:`app.api.limits.client_address`, and ``PLANIT_RATE_LIMITS=off`` lifts
  every limit.

Planning (``PlanAccess``) takes a key, or the grant the ``/explore`` page hands
its visitors in a cookie (:mod:`app.services.page_grants`); with
``PLANIT_API_READS_OPEN=false`` only a key (the page hands out no grant then). A grant's plans have
a bucket of their own per client address (:data:`EXPLORER_PLANS_PER_MINUTE`),
and :mod:`app.api.plans` allows them only what the page asks for.

The crowd's routes read a ``Bearer`` header as a labeling-session token
(:func:`app.api.deps.session_token`); the two never meet, because a route
depends on one or the other.

The key is checked in a short transaction of its own, not the request's
``SessionDep``: the check (and its ``last_used_at`` stamp) stands whether or not
the route succeeds, and routes that need no database do not open one. It does
not take one of ``app.state.db_slots``: a request may already hold its slot
while its dependencies resolve, and waiting for a second one could deadlock.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import partial
from typing import Annotated

import anyio
from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from app.api.limits import client_address
from app.db import SessionFactory, transaction
from app.ratelimit import RateLimiter
from app.services import api_keys
from app.services.page_grants import GRANT_COOKIE, verify_grant
from app.settings import Settings

#: What a 401 tells the client to do.
HOW_TO_GET_A_KEY = (
    "send `Authorization: Bearer KEY`; an operator creates keys with `planit keys create NAME`"
)


#: Plans per minute per client address under the ``/explore`` grant (the page makes two
#: per click: shortest and learned).
EXPLORER_PLANS_PER_MINUTE = 30


#: Declares the scheme in OpenAPI (Swagger UI's "Authorize" button); the header is parsed below.
BEARER_SCHEME = HTTPBearer(
    auto_error=False,
    scheme_name="ApiKey",
    description="An API key from `planit keys create NAME`: `Authorization: Bearer KEY`.",
)
_Documented = Annotated[HTTPAuthorizationCredentials | None, Depends(BEARER_SCHEME)]


@dataclass(frozen=True)
class ApiCaller:
    """A caller that presented a valid, unrevoked key."""

    key_id: int
    name: str
    #: The key's own limit; ``None`` follows ``PLANIT_API_KEY_RATE_LIMIT``.
    rate_limit_per_minute: int | None = None


def _unauthorized(message: str) -> HTTPException:
    return HTTPException(
        status.HTTP_401_UNAUTHORIZED, detail=message, headers={"WWW-Authenticate": "Bearer"}
    )


def presented_key(request: Request) -> str | None:
    """The key in ``Authorization: Bearer KEY``, ``None`` without the header; 401 if malformed."""
    header = request.headers.get("authorization")
    if header is None:
        return None
    scheme, _, credentials = header.partition(" ")
    if scheme.lower() != "bearer" or not credentials.strip():
        raise _unauthorized(f"the Authorization header must be `Bearer KEY`: {HOW_TO_GET_A_KEY}")
    return credentials.strip()


def _authenticate(factory: SessionFactory, plaintext: str) -> ApiCaller | None:
    with transaction(factory) as session:
        key = api_keys.authenticate(session, plaintext)
        if key is None:
            return None
        return ApiCaller(key.id, key.name, key.rate_limit_per_minute)


async def _caller(request: Request) -> ApiCaller | None:
    plaintext = presented_key(request)
    if plaintext is None:
        return None
    factory: SessionFactory = request.app.state.session_factory
    caller = await anyio.to_thread.run_sync(partial(_authenticate, factory, plaintext))
    if caller is None:
        # Wrong keys count against the address like keyless reads, so a client
        # trying keys in a loop is slowed to that rate (and to 429s).
        _limit_address(request)
        raise _unauthorized("this API key is not valid (unknown or revoked)")
    return caller


def _limit(request: Request, bucket: str, per_minute: int) -> None:
    settings: Settings = request.app.state.settings
    if not settings.rate_limits:  # PLANIT_RATE_LIMITS=off: load benchmarks from one address
        return
    limiter: RateLimiter = request.app.state.rate_limiter
    decision = limiter.hit(bucket, per_minute)
    if not decision.allowed:
        raise HTTPException(
            status.HTTP_429_TOO_MANY_REQUESTS,
            detail=f"rate limit of {per_minute} requests per minute exceeded; "
            f"retry in {decision.retry_after_s} s",
            headers={"Retry-After": str(decision.retry_after_s)},
        )


def _limit_address(request: Request) -> None:
    settings: Settings = request.app.state.settings
    _limit(request, f"ip:{client_address(request)}", settings.api_anonymous_rate_limit)


def _limit_key(request: Request, caller: ApiCaller) -> None:
    settings: Settings = request.app.state.settings
    per_minute = caller.rate_limit_per_minute or settings.api_key_rate_limit
    _limit(request, f"key:{caller.key_id}", per_minute)


async def read_access(request: Request, _scheme: _Documented) -> ApiCaller | None:
    """The caller of a read route: a key holder, or ``None`` when reads are open."""
    settings: Settings = request.app.state.settings
    caller = await _caller(request)
    if caller is not None:
        _limit_key(request, caller)
        return caller
    if not settings.api_reads_open:
        raise _unauthorized(f"this server's API needs a key for reads too: {HOW_TO_GET_A_KEY}")
    _limit_address(request)
    return None


async def key_required(request: Request, _scheme: _Documented) -> ApiCaller:
    """The caller of a keyed route; 401 without a valid key."""
    caller = await _caller(request)
    if caller is None:
        raise _unauthorized(f"this endpoint needs an API key: {HOW_TO_GET_A_KEY}")
    _limit_key(request, caller)
    return caller


@dataclass(frozen=True)
class ExplorerGrant:
    """A visitor of ``/explore`` planning under the page's grant (no key of their own)."""

    nonce: str


async def plan_access(request: Request, _scheme: _Documented) -> ApiCaller | ExplorerGrant:
    """The caller of the plan route: a key holder, or a visitor of ``/explore``; else 401."""
    caller = await _caller(request)
    if caller is not None:
        _limit_key(request, caller)
        return caller
    settings: Settings = request.app.state.settings
    if not settings.api_reads_open:
        # A server that wants a key for every read hands its model to no keyless planner.
        raise _unauthorized(f"this server's API needs a key for planning: {HOW_TO_GET_A_KEY}")
    nonce = verify_grant(
        settings.resolved_secret_key(), request.cookies.get(GRANT_COOKIE), time.time()
    )
    if nonce is None:
        raise _unauthorized(f"planning needs an API key: {HOW_TO_GET_A_KEY}")
    _limit(request, f"explore:{client_address(request)}", EXPLORER_PLANS_PER_MINUTE)
    return ExplorerGrant(nonce)


ReadAccess = Annotated[ApiCaller | None, Depends(read_access)]
KeyRequired = Annotated[ApiCaller, Depends(key_required)]
PlanAccess = Annotated[ApiCaller | ExplorerGrant, Depends(plan_access)]

_ERROR_SCHEMA = {
    "type": "object",
    "properties": {"detail": {"type": "string"}},
    "required": ["detail"],
}

#: OpenAPI ``responses`` for a route that depends on ``ReadAccess`` or ``KeyRequired``.
AUTH_RESPONSES: dict[int | str, dict[str, object]] = {
    401: {
        "description": "No key where one is needed, or a key that is unknown or revoked.",
        "content": {
            "application/json": {
                "schema": _ERROR_SCHEMA,
                "example": {"detail": "this API key is not valid (unknown or revoked)"},
            }
        },
        "headers": {"WWW-Authenticate": {"schema": {"type": "string"}, "example": "Bearer"}},
    },
    429: {
        "description": "Over the rate limit; retry after `Retry-After` seconds.",
        "content": {
            "application/json": {
                "schema": _ERROR_SCHEMA,
                "example": {
                    "detail": "rate limit of 600 requests per minute exceeded; retry in 1 s"
                },
            }
        },
        "headers": {"Retry-After": {"schema": {"type": "integer"}, "example": 1}},
    },
}
