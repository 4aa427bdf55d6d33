"""The OpenAPI document names every error a route can answer, each with the one error body.

FastAPI documents a route's success and, from ``app.schemas.errors.COMMON_RESPONSES``,
a 422; what routes declare with ``responses=`` comes on top. That drifts: a service
that starts raising ``Conflict`` does not document it. So after FastAPI has built the
document, :func:`add_error_responses` sets each operation's 4xx responses from what its
code can raise, in one place:

* **422** when the route takes a parameter or a body (request validation), or its code
  raises ``Invalid`` or a 422 itself;
* **413** when it takes a body (:class:`app.middleware.BodySizeLimit`);
* **503** (with ``Retry-After``) when it opens a database session (``SessionDep``):
  the database cannot be reached (``app.api.errors``, docs/architecture.md "Database");
* from its dependencies and its endpoint, followed through every function of ``app``
  they name (:func:`raised_statuses`): each ``app.services.errors`` class they raise
  (mapped by ``app.api.errors.STATUS_OF``) and each ``HTTPException`` with a 4xx status
  (the API key's 401 and 429, for example).

The reading is by name, so it errs on the side of documenting: a function that only
*catches* ``NotFound`` counts as raising it. Every 4xx is ``application/json`` with
``ErrorOut`` (what ``app.api.errors`` and FastAPI send); a description, headers and an
example a route declared for that status are kept.
"""

from __future__ import annotations

import inspect
import re
import types
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from fastapi import FastAPI
from fastapi.dependencies.models import Dependant
from fastapi.routing import APIRoute, RouteContext, iter_route_contexts
from starlette.exceptions import HTTPException
from starlette.routing import BaseRoute

from app.api.deps import get_session
from app.api.errors import STATUS_OF
from app.services.errors import ServiceError

#: Where the followed functions must live: our own code, not libraries.
OWN_PACKAGES = ("app.",)

_HTTP_CONSTANT = re.compile(r"^HTTP_(4\d\d)_")

#: What each status means, for routes that declare no description of their own.
DESCRIPTIONS: dict[int, str] = {
    400: "The request cannot be carried out as asked (the detail says why).",
    401: "No credentials where they are needed (an API key, or a labeling session's token), "
    "or credentials that are not valid.",
    403: "The caller may not do this (the detail says why and what to do instead).",
    404: "A thing the request names does not exist.",
    409: "The request contradicts what is stored (already submitted, a task not yours to "
    "submit now, no video yet).",
    413: "The request body is over `PLANIT_MAX_REQUEST_BYTES`.",
    422: "The request is not acceptable: not valid JSON, outside its schema, or content "
    "that is refused (the detail says why; validation lists each field under `errors`).",
    429: "Over the rate limit; retry after `Retry-After` seconds.",
    503: "The database cannot be reached just now; retry after `Retry-After` seconds.",
}

#: One example body per status, for routes that declare none.
EXAMPLES: dict[int, dict[str, Any]] = {
    400: {"detail": "the request cannot be carried out as asked"},
    401: {"detail": "this API key is not valid (unknown or revoked)"},
    403: {"detail": "the annotator was banned: no new tasks"},
    404: {"detail": "environment 'nowhere' does not exist"},
    409: {"detail": "assignment 7 was already submitted"},
    413: {"detail": "request body is 2000000 bytes; at most 1048576 are accepted"},
    503: {"detail": "the database is unavailable (OperationalError); try again shortly"},
    422: {
        "detail": "segments[0].start_s: Input should be greater than or equal to 0",
        "errors": [
            {
                "field": "segments[0].start_s",
                "message": "Input should be greater than or equal to 0",
                "type": "greater_than_equal",
            }
        ],
    },
    429: {"detail": "rate limit of 600 requests per minute exceeded; retry in 1 s"},
}

ERROR_SCHEMA_REF = "#/components/schemas/ErrorOut"


def _status_of(error: type[ServiceError]) -> int:
    return next((code for cls, code in STATUS_OF.items() if issubclass(error, cls)), 400)


def _names(code: types.CodeType) -> Iterator[str]:
    """Every name a code object (and the functions and classes nested in it) refers to."""
    yield from code.co_names
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            yield from _names(const)


def _ints(code: types.CodeType) -> Iterator[int]:
    for const in code.co_consts:
        if isinstance(const, int) and not isinstance(const, bool):
            yield const
        elif isinstance(const, types.CodeType):
            yield from _ints(const)


def _own(obj: object) -> bool:
    return str(getattr(obj, "__module__", "") or "").startswith(OWN_PACKAGES)


def _functions_of(cls: type) -> Iterator[Callable[..., Any]]:
    for member in vars(cls).values():
        target = member.__func__ if isinstance(member, (staticmethod, classmethod)) else member
        if inspect.isfunction(target):
            yield target


def raised_statuses(
    function: Callable[..., Any], seen: set[Callable[..., Any]] | None = None
) -> set[int]:
    """The 4xx statuses ``function`` and the functions of ``app`` it names can raise."""
    seen = set() if seen is None else seen
    function = inspect.unwrap(function)
    if function in seen or not inspect.isfunction(function):
        return set()
    seen.add(function)
    code = function.__code__
    names = set(_names(code))
    scope: dict[str, Any] = {**function.__globals__}
    if function.__closure__:
        scope.update(
            (name, cell.cell_contents)
            for name, cell in zip(code.co_freevars, function.__closure__, strict=True)
            if cell.cell_contents is not None
        )
    found: set[int] = set()
    referenced: list[object] = [scope[name] for name in names if name in scope]
    modules = [obj for obj in referenced if isinstance(obj, types.ModuleType)]
    referenced += [
        getattr(module, name)
        for module in modules
        if module.__name__.startswith(OWN_PACKAGES)
        for name in names
        if hasattr(module, name)
    ]
    raises_http = False
    for obj in referenced:
        if isinstance(obj, type) and issubclass(obj, ServiceError):
            found.add(_status_of(obj))
        elif isinstance(obj, type) and issubclass(obj, HTTPException):
            raises_http = True
        elif isinstance(obj, type) and _own(obj):
            for method in _functions_of(obj):
                found |= raised_statuses(method, seen)
        elif inspect.isfunction(obj) and _own(obj):
            found |= raised_statuses(obj, seen)
    if raises_http:
        found |= {int(m.group(1)) for name in names if (m := _HTTP_CONSTANT.match(name))}
        found |= {n for n in _ints(code) if 400 <= n < 500}
    return found


def _dependants(dependant: Dependant) -> Iterator[Dependant]:
    yield dependant
    for sub in dependant.dependencies:
        yield from _dependants(sub)


def route_error_statuses(route: APIRoute | RouteContext) -> set[int]:
    """Every 4xx ``route`` can answer, and 503 where it uses the database (see the
    module's docstring)."""
    found: set[int] = set()
    takes_input = False
    seen: set[Callable[..., Any]] = set()
    for dependant in _dependants(route.dependant):
        if dependant.call is get_session:
            found.add(503)
        takes_input = takes_input or bool(
            dependant.path_params
            or dependant.query_params
            or dependant.header_params
            or dependant.cookie_params
            or dependant.body_params
        )
        if dependant.call is not None:
            found |= raised_statuses(dependant.call, seen)
    if route.body_field is not None:
        found |= {413, 422}
    if takes_input:
        found.add(422)
    return found


def _error_response(status: int, declared: dict[str, Any] | None) -> dict[str, Any]:
    """The response object for ``status``: ErrorOut as JSON, keeping what the route declared."""
    declared = declared or {}
    example: Any = EXAMPLES.get(status, {"detail": "…"})
    for media in declared.get("content", {}).values():
        example = media.get("example", example)
    response: dict[str, Any] = {
        "description": declared.get("description") or DESCRIPTIONS.get(status, "An error."),
        "content": {"application/json": {"schema": {"$ref": ERROR_SCHEMA_REF}, "example": example}},
    }
    if "headers" in declared:
        response["headers"] = declared["headers"]
    elif status in (429, 503):
        response["headers"] = {"Retry-After": {"schema": {"type": "integer"}, "example": 1}}
    return response


def add_error_responses(document: dict[str, Any], routes: Sequence[BaseRoute]) -> dict[str, Any]:
    """Set every operation's 4xx responses in ``document`` from what its route can raise."""
    for route in iter_route_contexts(routes):
        if not isinstance(route.original_route, APIRoute) or not route.include_in_schema:
            continue
        item = document.get("paths", {}).get(route.path_format)
        if item is None:
            continue
        statuses = route_error_statuses(route)
        for method in route.methods or ():
            operation = item.get(method.lower())
            if operation is None:
                continue
            responses: dict[str, Any] = operation.setdefault("responses", {})
            declared = {
                code: responses.pop(code)
                for code in list(responses)
                if code[0] == "4" or code == "503"
            }
            for status in sorted(statuses):
                responses[str(status)] = _error_response(status, declared.get(str(status)))
    return document


def install_error_responses(app: FastAPI) -> None:
    """Make ``app.openapi()`` document every route's error responses.

    FastAPI builds the document once (again only when routes are added); each new
    build is completed here once.
    """
    generate = app.openapi
    completed: list[dict[str, Any]] = []

    def openapi() -> dict[str, Any]:
        document = generate()
        if not completed or completed[0] is not document:
            completed[:] = [add_error_responses(document, app.routes)]
        return document

    app.openapi = openapi  # type: ignore[method-assign]
