"""The API's documentation pages, ``/docs`` (Swagger UI) and ``/redoc``, served offline.

FastAPI's own pages load their scripts and fonts from a CDN, so on a machine
without internet ``/docs`` is blank. These load the same pages' assets from
``static/vendor/`` (versions and licences in its README), and no font from
Google: not one request leaves the server. Each page carries its own
Content-Security-Policy (:func:`app.middleware.docs_policy`): the one inline
script Swagger UI's page has is allowed by its hash, nothing else inline runs.
"""

from __future__ import annotations

import re

from fastapi import APIRouter, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse

from app.middleware import docs_policy
from app.web import static_url

router = APIRouter(include_in_schema=False)

TITLE = "PlanIt API"


#: An inline ``<script>`` element's text (one without ``src``).
_INLINE_SCRIPT = re.compile(r"<script>(.*?)</script>", re.DOTALL)


def _with_policy(page: HTMLResponse) -> HTMLResponse:
    """``page`` with :func:`app.middleware.docs_policy` allowing exactly its inline scripts."""
    body = bytes(page.body).decode()
    page.headers["Content-Security-Policy"] = docs_policy(_INLINE_SCRIPT.findall(body))
    return page


@router.get("/docs")
def swagger_ui(request: Request) -> HTMLResponse:
    """Swagger UI over ``/openapi.json``, from our own static files."""
    return _with_policy(
        get_swagger_ui_html(
            openapi_url=request.app.openapi_url or "/openapi.json",
            title=f"{TITLE}: interactive docs",
            swagger_js_url=static_url("vendor/swagger-ui-bundle.js"),
            swagger_css_url=static_url("vendor/swagger-ui.css"),
            swagger_favicon_url=static_url("vendor/swagger-favicon-32x32.png"),
            # No badge fetched from validator.swagger.io.
            swagger_ui_parameters={"validatorUrl": None},
        )
    )


@router.get("/redoc")
def redoc(request: Request) -> HTMLResponse:
    """ReDoc over ``/openapi.json``, from our own static files, without Google Fonts."""
    return _with_policy(
        get_redoc_html(
            openapi_url=request.app.openapi_url or "/openapi.json",
            title=f"{TITLE}: reference",
            redoc_js_url=static_url("vendor/redoc.standalone.js"),
            redoc_favicon_url=static_url("vendor/swagger-favicon-32x32.png"),
            with_google_fonts=False,
        )
    )
