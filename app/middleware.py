"""ASGI middleware: a 413 for request bodies over the limit, and security headers.

``BodySizeLimit``: a declared ``Content-Length`` over the limit is refused before
anything is read; a body sent without one (chunked) is counted as it arrives and
refused as soon as it passes the limit, so a client cannot make the server buffer more.

``SecurityHeaders``: every response gets a Content-Security-Policy (unless the
route set its own, as ``/docs`` does), ``X-Frame-Options: DENY``,
``X-Content-Type-Options: nosniff``, ``Referrer-Policy: same-origin``, and, on
HTTPS requests only, ``Strict-Transport-Security`` (docs/architecture.md,
"Security headers").
"""

from __future__ import annotations

import base64
import hashlib
import json
from collections.abc import Iterable

from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send


class BodyTooLarge(HTTPException):
    """Raised from ``receive``; an HTTPException so FastAPI's body parsing passes it on."""

    def __init__(self, max_bytes: int) -> None:
        super().__init__(413, f"request body is over {max_bytes} bytes; at most that is accepted")


class BodySizeLimit:
    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def _refuse(self, send: Send, size: str) -> None:
        body = json.dumps(
            {"detail": f"request body is {size} bytes; at most {self.max_bytes} are accepted"}
        ).encode()
        await send(
            {
                "type": "http.response.start",
                "status": 413,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"content-length", str(len(body)).encode()),
                    (b"connection", b"close"),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.max_bytes:
            await self._refuse(send, declared.decode())
            return
        received = 0
        started = False

        async def counting_receive() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    raise BodyTooLarge(self.max_bytes)
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, counting_receive, tracking_send)
        except BodyTooLarge:
            if not started:
                await self._refuse(send, f"more than {self.max_bytes}")


def _policy(**directives: str) -> str:
    base = {
        "default-src": "'self'",
        "script-src": "'self'",
        "style-src": "'self'",
        # data: for the pages' empty favicon (``<link rel="icon" href="data:,">``).
        "img-src": "'self' data:",
        "media-src": "'self'",
        "connect-src": "'self'",
        "font-src": "'self'",
        "object-src": "'none'",
        "base-uri": "'self'",
        "form-action": "'self'",
        "frame-ancestors": "'none'",
    }
    base.update({name.replace("_", "-"): value for name, value in directives.items()})
    return "; ".join(f"{name} {value}" for name, value in base.items())


#: Every page but the admin's and the API docs: nothing from outside, no inline script or style.
STRICT_POLICY = _policy()
#: The admin pages place the timeline's segments with ``style`` attributes.
ADMIN_POLICY = _policy(style_src="'self' 'unsafe-inline'")


def docs_policy(inline_scripts: Iterable[str]) -> str:
    """The policy of ``/docs`` and ``/redoc``: the vendored Swagger UI and ReDoc style
    themselves inline and use ``data:`` images and ``blob:`` workers; inline scripts
    run only if they are exactly ``inline_scripts`` (by hash)."""
    hashes = " ".join(
        f"'sha256-{base64.b64encode(hashlib.sha256(s.encode()).digest()).decode()}'"
        for s in inline_scripts
    )
    return _policy(
        script_src=f"'self' {hashes}".strip(),
        style_src="'self' 'unsafe-inline'",
        img_src="'self' data:",
        worker_src="'self' blob:",
    )


#: Headers every response carries (the policy and HSTS are added per request).
FIXED_HEADERS = (
    (b"x-frame-options", b"DENY"),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"same-origin"),
)
HSTS = (b"strict-transport-security", b"max-age=31536000")


def policy_for(path: str) -> str:
    """The Content-Security-Policy of a response to ``path`` that did not set its own."""
    return ADMIN_POLICY if path == "/admin" or path.startswith("/admin/") else STRICT_POLICY


class SecurityHeaders:
    """Adds the security headers to every HTTP response (see the module docstring)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        policy = policy_for(scope["path"]).encode()
        https = scope.get("scheme") == "https"

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                names = {name.lower() for name, _ in headers}
                if b"content-security-policy" not in names:
                    headers.append((b"content-security-policy", policy))
                headers.extend(h for h in FIXED_HEADERS if h[0] not in names)
                if https and HSTS[0] not in names:
                    headers.append(HSTS)
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, with_headers)
