"""HMAC-SHA256 signing under the service's secret key, shared by every signed token.

Each use names its own *label* (``admin-session``, ``explore``, ``annotator`` …),
so a value signed for one purpose is never accepted for another. Nothing here
raises on what a client sends: a missing, overlong, non-ASCII or tampered token
simply does not verify.
"""

from __future__ import annotations

import hashlib
import hmac

#: Length of the hex MAC in a :func:`sign`\ ed value (128 bits).
SIGNED_MAC_CHARS = 32
#: Longest token :func:`tokens_match` and :func:`unsign` look at.
MAX_TOKEN_CHARS = 512


def mac(secret: str, label: str, payload: str) -> str:
    """The hex HMAC-SHA256 of ``label:payload`` under ``secret``."""
    return hmac.new(secret.encode(), f"{label}:{payload}".encode(), hashlib.sha256).hexdigest()


def tokens_match(expected: str, presented: str | None) -> bool:
    """Constant-time comparison that refuses a missing or non-ASCII token instead of raising."""
    if not presented or len(presented) > MAX_TOKEN_CHARS or not presented.isascii():
        return False
    return hmac.compare_digest(expected, presented)


def sign(secret: str, label: str, value: str) -> str:
    """``VALUE.MAC``: ``value`` (ASCII; it may hold dots) and its truncated MAC."""
    return f"{value}.{mac(secret, label, value)[:SIGNED_MAC_CHARS]}"


def unsign(secret: str, label: str, token: str | None) -> str | None:
    """The value :func:`sign` put in ``token`` if its MAC is genuine, else ``None``."""
    if not token or len(token) > MAX_TOKEN_CHARS or not token.isascii():
        return None
    value, dot, presented = token.rpartition(".")
    if not dot or not value:
        return None
    expected = mac(secret, label, value)[:SIGNED_MAC_CHARS]
    return value if tokens_match(expected, presented) else None
