"""Signed admin-session cookies and the CSRF tokens derived from them.

Nothing is stored server-side. A session is the token
``v1.NAME.ISSUED.SID.CSRF.MAC``: the admin's name (URL-safe base64, so any
character is fine), the issue time (Unix seconds), a random session id, the
session's random CSRF secret and an HMAC-SHA256 under the service's secret key
of all of them. Changing any part breaks the MAC; it expires
:data:`SESSION_TTL_S` after it was issued, logged out or not (logging out
deletes the cookie; a copy taken before stays valid until then, see
docs/admin.md).

A form's CSRF token is an HMAC of a fixed label under the session's CSRF secret:
another site can make the browser send the cookie but cannot read it, so it
cannot know the token. The login form, which has no session yet, gets a
*pre-session* cookie holding a random nonce instead; its token is an HMAC of the
nonce under the service's secret key (double submit, bound to that browser).
"""

from __future__ import annotations

import base64
import binascii
import hmac
import secrets
from dataclasses import dataclass

from app.services.signing import MAX_TOKEN_CHARS, mac
from app.services.signing import tokens_match as tokens_match  # re-exported for the routes

#: Cookie holding the admin session.
SESSION_COOKIE = "planit_admin"
#: Cookie holding the login form's nonce (path ``/admin/login`` only).
LOGIN_COOKIE = "planit_admin_login"
#: How long a session lasts after the login, seconds.
SESSION_TTL_S = 12 * 3600
#: How long a login form may be submitted after it was shown, seconds.
LOGIN_FORM_TTL_S = 3600
VERSION = "v1"


@dataclass(frozen=True)
class AdminSession:
    """A verified session: who, since when, and its secrets."""

    name: str
    issued_at: int
    session_id: str
    csrf_secret: str


def issue_session(secret: str, name: str, now: float) -> str:
    """A new session token for ``name`` issued at ``now`` (seconds since the epoch)."""
    encoded = base64.urlsafe_b64encode(name.encode()).decode().rstrip("=")
    payload = f"{VERSION}.{encoded}.{int(now)}.{secrets.token_hex(16)}.{secrets.token_hex(32)}"
    return f"{payload}.{mac(secret, 'admin-session', payload)}"


def verify_session(secret: str, token: str | None, now: float) -> AdminSession | None:
    """The session ``token`` holds if it is genuine and unexpired, else ``None``."""
    # A cookie is whatever the client sends: ASCII only (compare_digest raises on
    # other text, and "²".isdigit() is true), bounded, in exactly six parts.
    if not token or len(token) > MAX_TOKEN_CHARS or not token.isascii():
        return None
    parts = token.split(".")
    if len(parts) != 6 or parts[0] != VERSION:
        return None
    _, encoded, issued, session_id, csrf_secret, presented = parts
    if not hmac.compare_digest(presented, mac(secret, "admin-session", token.rpartition(".")[0])):
        return None
    if not issued.isdigit() or not 0 <= now - int(issued) <= SESSION_TTL_S:
        return None
    try:
        name = base64.urlsafe_b64decode(encoded + "=" * (-len(encoded) % 4)).decode()
    except (binascii.Error, UnicodeDecodeError):
        return None
    return AdminSession(name, int(issued), session_id, csrf_secret)


def session_csrf_token(session: AdminSession) -> str:
    """The CSRF token of ``session`` (the same for the whole session)."""
    return mac(session.csrf_secret, "admin-csrf", session.session_id)


def issue_login_nonce() -> str:
    """A random nonce for the login form's pre-session cookie."""
    return secrets.token_hex(16)


def login_csrf_token(secret: str, nonce: str) -> str:
    """The login form's CSRF token for the pre-session cookie's ``nonce``."""
    return mac(secret, "admin-login-csrf", nonce)
