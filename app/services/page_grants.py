"""Short-lived grants that let the ``/explore`` page plan without an API key.

Planning is a keyed call (it costs CPU), but the explorer is a public page. Each
page load gets a grant: ``ISSUED.NONCE.MAC``, an HMAC-SHA256 under the
service's secret key of when it was issued and a random nonce. It travels in an
``HttpOnly``, ``SameSite=Strict`` cookie scoped to the plan route, so another
site cannot spend it, and it expires after :data:`GRANT_TTL_S`. The nonce names
the grant's own rate-limit bucket; nothing is stored server-side.
"""

from __future__ import annotations

import hmac
import secrets

from app.services.signing import mac

#: Cookie holding an explorer grant.
GRANT_COOKIE = "planit_explore"
#: How long a page load may plan, seconds.
GRANT_TTL_S = 3600
#: Length of the hex MAC kept in the token (128 bits).
MAC_HEX_CHARS = 32


def _mac(secret: str, payload: str) -> str:
    return mac(secret, "explore", payload)[:MAC_HEX_CHARS]


def issue_grant(secret: str, now: float) -> str:
    """A new grant token issued at ``now`` (seconds since the epoch)."""
    payload = f"{int(now)}.{secrets.token_hex(8)}"
    return f"{payload}.{_mac(secret, payload)}"


def verify_grant(secret: str, token: str | None, now: float) -> str | None:
    """The grant's nonce if ``token`` is genuine and unexpired, else ``None``."""
    # A cookie is whatever the client sends: refuse non-ASCII before comparing MACs
    # (compare_digest raises on it) or parsing digits ("²".isdigit() is true).
    if not token or len(token) > 128 or not token.isascii():
        return None
    issued, _, rest = token.partition(".")
    nonce, _, mac = rest.partition(".")
    if not (issued.isdigit() and nonce and mac):
        return None
    if not hmac.compare_digest(mac, _mac(secret, f"{issued}.{nonce}")):
        return None
    age = now - int(issued)
    return nonce if 0 <= age <= GRANT_TTL_S else None
