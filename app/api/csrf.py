"""Cross-site request forgery on the crowd flow: what another site's page cannot send.

Two kinds of post reach the crowd routes:

- **The pages' forms** (``POST /crowd/start``, ``POST /crowd/finish``) carry a
  ``csrf_token`` field: the HMAC, under the service's secret key, of a random
  nonce held in the ``planit_crowd_csrf`` cookie (``HttpOnly``, path ``/crowd``;
  double submit: another site can make the browser send the cookie but can read
  neither it nor the page, so it cannot know the token). The post's ``Origin``
  (or, without one, its ``Referer``) must also be this site.
- **JSON posts to the crowd API** (``/api/v1/crowd/…``, ``/api/v1/labels``). One
  with a ``Bearer`` token cannot be forged (a browser never adds that header by
  itself). One without it (the labeling page's, authorised by the session
  cookie, or a session start) must declare ``Content-Type: application/json``,
  which a cross-site form cannot send and a cross-site script can only send
  after a CORS preflight this server refuses, and must come from this site (or
  from a ``PLANIT_CORS_ORIGINS`` origin) when it names an origin at all.
"""

from __future__ import annotations

import re
import secrets
from typing import Annotated
from urllib.parse import urlsplit

from fastapi import Depends, HTTPException, Request, Response, status

from app.api.deps import SessionTokenDep, SettingsDep
from app.services.signing import mac, tokens_match
from app.settings import Settings

#: Cookie holding the crowd forms' nonce.
CSRF_COOKIE = "planit_crowd_csrf"
#: The form field that carries the token.
CSRF_FIELD = "csrf_token"
_LABEL = "crowd-csrf"
_NONCE = re.compile(r"[0-9a-f]{32}")


def _origin(url: str) -> str:
    parts = urlsplit(url.strip())
    return f"{parts.scheme}://{parts.netloc}".lower()


def same_origin(request: Request, settings: Settings) -> bool:
    """Whether the request's ``Origin`` (else ``Referer``) is this site or a CORS origin.

    True when the browser sent neither (some privacy settings drop both); the form
    token or the JSON content type is then what refuses a forgery.
    """
    allowed = {
        _origin(str(request.base_url)),
        _origin(settings.public_base_url),
        *(_origin(o) for o in settings.cors_origins),
    }
    origin = request.headers.get("origin")
    if origin is not None:
        return origin != "null" and _origin(origin) in allowed
    referer = request.headers.get("referer")
    return not referer or _origin(referer) in allowed


def form_nonce(request: Request) -> str:
    """The browser's form nonce from its cookie, or a new one (then set it with
    :func:`set_form_cookie`)."""
    nonce = request.cookies.get(CSRF_COOKIE, "")
    return nonce if _NONCE.fullmatch(nonce) else secrets.token_hex(16)


def form_token(settings: Settings, nonce: str) -> str:
    """The ``csrf_token`` a form of the browser holding ``nonce`` carries."""
    return mac(settings.resolved_secret_key(), _LABEL, nonce)


def set_form_cookie(response: Response, nonce: str, settings: Settings) -> None:
    """Keep ``nonce`` in the browser for the crowd pages' forms."""
    response.set_cookie(
        CSRF_COOKIE,
        nonce,
        httponly=True,
        samesite="lax",
        path="/crowd",
        secure=settings.secure_cookies,
    )


def form_is_genuine(request: Request, settings: Settings, presented: str | None) -> bool:
    """Whether a crowd form post came from our page in this browser (token and origin)."""
    nonce = request.cookies.get(CSRF_COOKIE, "")
    if not _NONCE.fullmatch(nonce) or not same_origin(request, settings):
        return False
    return tokens_match(form_token(settings, nonce), presented)


def _is_json(request: Request) -> bool:
    media_type = request.headers.get("content-type", "").split(";", 1)[0].strip().lower()
    return media_type == "application/json" or (
        media_type.startswith("application/") and media_type.endswith("+json")
    )


def _has_bearer(request: Request) -> bool:
    scheme, _, credentials = request.headers.get("authorization", "").partition(" ")
    return scheme.lower() == "bearer" and bool(credentials.strip())


async def check_json_post(request: Request, settings: SettingsDep) -> None:
    """Refuse a crowd API post a cross-site page could have made the browser send.

    A ``Bearer`` request passes. Any other must come from this site (403) and be
    ``application/json`` (415).
    """
    if _has_bearer(request):
        return
    if not same_origin(request, settings):
        raise HTTPException(
            status.HTTP_403_FORBIDDEN,
            detail="cross-site request refused: post from this site's pages or send a Bearer token",
        )
    if not _is_json(request):
        raise HTTPException(
            status.HTTP_415_UNSUPPORTED_MEDIA_TYPE,
            detail="send the body as JSON with Content-Type: application/json",
        )


async def json_post_token(
    request: Request, token: SessionTokenDep, settings: SettingsDep
) -> str | None:
    """The session token of a crowd API post that passed :func:`check_json_post`."""
    await check_json_post(request, settings)
    return token


#: The session token of a JSON post to the crowd API, checked against forgery.
JsonPostTokenDep = Annotated[str | None, Depends(json_post_token)]
