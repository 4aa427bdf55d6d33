"""Error responses: every 4xx carries a ``detail`` string that says what to change.

Service errors map to status codes here, so services stay free of HTTP. Body
validation errors keep FastAPI's per-field list under ``errors`` and add one
readable ``detail`` line naming the first offending field
(``segments[0].start_s: Input should be greater than or equal to 0``).

A body that cannot be parsed as JSON at all is one of those 422s too, with the
error type ``json_invalid``: a syntax error (FastAPI's own), and also bytes that
are not UTF-8, an integer over Python's 4300 digits or nesting deeper than the
parser's recursion limit, for which FastAPI would answer a bare 400.

When the database cannot be reached (a refused or dropped connection, a connect
or statement timeout, no pooled connection free in time), the answer is 503 with
``Retry-After``, never a 500: JSON under ``/api/``, a short page elsewhere. Text the
database cannot hold (psycopg refuses a NUL before sending it, a server refuses a
character its encoding lacks: :func:`_text_refused`) is a 422: the routes check what they
bind, so one that reaches the database is logged as a missed check, but it is the
client's value. Every other ``DataError`` (a division by zero, an overflow) is a bug
and stays a 500.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

from fastapi import FastAPI, Request, status
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from sqlalchemy.exc import DataError, DBAPIError, OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from starlette.exceptions import HTTPException
from starlette.formparsers import MultiPartException

from app.services.errors import (
    Conflict,
    Forbidden,
    Invalid,
    NotFound,
    RateLimited,
    ServiceError,
    Unauthorized,
)
from app.web import templates

log = logging.getLogger("planit.app")

STATUS_OF: dict[type[ServiceError], int] = {
    Unauthorized: status.HTTP_401_UNAUTHORIZED,
    NotFound: status.HTTP_404_NOT_FOUND,
    Forbidden: status.HTTP_403_FORBIDDEN,
    Conflict: status.HTTP_409_CONFLICT,
    Invalid: status.HTTP_422_UNPROCESSABLE_CONTENT,
    RateLimited: status.HTTP_429_TOO_MANY_REQUESTS,
}


def field_path(loc: Sequence[str | int]) -> str:
    """``("body", "segments", 0, "start_s")`` → ``segments[0].start_s``."""
    path = ""
    for part in loc[1:] if loc and loc[0] in ("body", "query", "path") else loc:
        path += f"[{part}]" if isinstance(part, int) else f".{part}" if path else str(part)
    return path or "body"


async def _service_error(_request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, ServiceError)
    code = next(
        (c for cls, c in STATUS_OF.items() if isinstance(exc, cls)), status.HTTP_400_BAD_REQUEST
    )
    body: dict[str, Any] = {"detail": str(exc)}
    if isinstance(exc, Invalid) and exc.field:
        body["field"] = exc.field
    return JSONResponse(body, status_code=code)


def _readable(error: dict[str, Any]) -> dict[str, Any]:
    if error.get("type") == "json_invalid":
        # loc is ("body", offset): say where the JSON broke instead of a bare "[12]".
        where = error.get("loc", ("body", "?"))[-1]
        reason = error.get("ctx", {}).get("error", "")
        return {
            "field": "body",
            "message": f"not valid JSON at character {where}: {reason}".rstrip(": "),
            "type": "json_invalid",
        }
    return {
        "field": field_path(error.get("loc", ())),
        "message": error.get("msg", ""),
        "type": error.get("type"),
    }


async def _validation_error(_request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errors = [_readable(e) for e in exc.errors()]
    first = errors[0] if errors else {"field": "body", "message": "invalid request"}
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return JSONResponse(
        {"detail": f"{first['field']}: {first['message']}{more}", "errors": errors[:20]},
        status_code=status.HTTP_422_UNPROCESSABLE_CONTENT,
    )


def _unparsable(exc: HTTPException) -> str | None:
    """Why a body could not be read as JSON, when ``exc`` is FastAPI's 400 for that."""
    cause = exc.__cause__
    if exc.status_code != status.HTTP_400_BAD_REQUEST:
        return None
    if isinstance(cause, UnicodeDecodeError):
        return f"not UTF-8 at byte {cause.start}"
    if isinstance(cause, RecursionError):
        return "nested too deeply"
    if isinstance(cause, ValueError):
        return str(cause).split(";", 1)[0]
    return None


def _unreadable_form(exc: HTTPException) -> str | None:
    """Why a form body could not be read (Starlette's 400 for a multipart body without a
    boundary, a part too large …), or None."""
    if exc.status_code != status.HTTP_400_BAD_REQUEST:
        return None
    seen: BaseException | None = exc
    for _ in range(8):  # the chain FastAPI and Starlette build is two or three deep
        seen = seen.__cause__ or seen.__context__ if seen is not None else None
        if isinstance(seen, MultiPartException):
            return seen.message
    return None


async def _http_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, HTTPException)
    reason = _unparsable(exc)
    kind = "json_invalid"
    if reason is not None:
        message = f"not valid JSON: {reason}"
    elif (form := _unreadable_form(exc)) is not None:
        message, kind = f"not a readable form: {form}", "form_invalid"
    else:
        return await http_exception_handler(request, exc)
    return JSONResponse(
        {
            "detail": f"body: {message}",
            "errors": [{"field": "body", "message": message, "type": kind}],
        },
        status_code=status.HTTP_422_UNPROCESSABLE_CONTENT,
    )


async def _rate_limited(request: Request, exc: Exception) -> Response:
    """429 with ``Retry-After``: the JSON ``detail`` under ``/api/``, a polite page elsewhere."""
    assert isinstance(exc, RateLimited)
    headers = {"Retry-After": str(exc.retry_after_s)}
    code = status.HTTP_429_TOO_MANY_REQUESTS
    if request.url.path.startswith("/api/"):
        return JSONResponse({"detail": str(exc)}, status_code=code, headers=headers)
    path = request.url.path
    crowd = path == "/" or path.startswith("/crowd")
    query = f"?{request.url.query}" if request.url.query else ""
    if crowd and request.method != "GET":  # a form's post: back to the entry page
        again = "/crowd"
    elif request.method == "GET":  # the page asked for, query (a worker's platform ids) and all
        again = path + query
    elif path == "/admin/login":
        again = path
    else:  # a form's post: back to where forms live, not to a route with no GET
        again = "/admin" if path.startswith("/admin") else "/"
    return templates.TemplateResponse(
        request,
        "crowd/slow_down.html",
        {
            "retry_after_s": exc.retry_after_s,
            "reason": str(exc),
            "again_url": again,
            "crowd": crowd,
        },
        status_code=code,
        headers=headers,
    )


#: Seconds a client is asked to wait when the database is unreachable.
DATABASE_RETRY_AFTER_S = 5


#: SQLSTATEs of text the server cannot store: character_not_in_repertoire and
#: untranslatable_character.
TEXT_SQLSTATES = frozenset({"22021", "22P05"})


#: How psycopg words its refusal of a NUL in text (raised before the server sees it, so
#: without a SQLSTATE).
NUL_REFUSAL = "cannot contain NUL (0x00) bytes"


def _text_refused(exc: DataError) -> bool:
    """Whether the value refused is text the database cannot hold: a NUL, which psycopg
    refuses itself, or a character the server's encoding lacks. Any other DataError (the
    driver's or the server's: a division by zero, an overflow, a bad timestamp) is not."""
    sqlstate = getattr(exc.orig, "sqlstate", None)
    return sqlstate in TEXT_SQLSTATES or (sqlstate is None and NUL_REFUSAL in str(exc.orig))


async def _database_unavailable(request: Request, exc: Exception) -> Response:
    """503 with ``Retry-After`` while the database is unreachable; 422 for text it cannot
    hold (:func:`_text_refused`); other database errors (a constraint, a bug) stay 500s."""
    if isinstance(exc, DataError) and _text_refused(exc):
        log.warning("a request's text reached the database unchecked: %s", exc.orig)
        return JSONResponse(
            {"detail": "a value in this request cannot be stored or compared (e.g. a NUL)"},
            status_code=status.HTTP_422_UNPROCESSABLE_CONTENT,
        )
    if isinstance(exc, DBAPIError) and not (
        isinstance(exc, OperationalError) or exc.connection_invalidated
    ):
        raise exc
    headers = {"Retry-After": str(DATABASE_RETRY_AFTER_S)}
    code = status.HTTP_503_SERVICE_UNAVAILABLE
    detail = f"the database is unavailable ({exc.__class__.__name__}); try again shortly"
    if request.url.path.startswith("/api/"):
        return JSONResponse({"detail": detail}, status_code=code, headers=headers)
    return templates.TemplateResponse(
        request,
        "unavailable.html",
        {"retry_after_s": DATABASE_RETRY_AFTER_S, "again_url": request.url.path},
        status_code=code,
        headers=headers,
    )


def install_error_handlers(app: FastAPI) -> None:
    """Map service errors, validation errors, unparsable bodies and an unreachable
    database to their answers (JSON, but a rate limit or an outage on a page is a page)."""
    app.add_exception_handler(RateLimited, _rate_limited)
    app.add_exception_handler(ServiceError, _service_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(HTTPException, _http_error)
    app.add_exception_handler(DBAPIError, _database_unavailable)
    app.add_exception_handler(PoolTimeout, _database_unavailable)
