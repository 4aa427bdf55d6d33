"""API keys: create (the plaintext is returned once), list, revoke, authenticate.

A key is ``planit_`` followed by 43 URL-safe characters: 32 bytes (256 bits)
from :mod:`secrets`. Only its SHA-256 is stored. A slow password hash (bcrypt,
Argon2) is not needed and would cost every request milliseconds: it exists to
make guessing *low-entropy* secrets expensive, and a 256-bit random key cannot
be guessed or brute-forced from its hash at any speed. The hash is looked up
through a unique index, so authentication does not compare the presented key
against stored secrets character by character; the final comparison uses
:func:`hmac.compare_digest` all the same.

Services flush and never commit; the caller owns the transaction.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import hmac
import secrets
from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.models import ApiKey, utcnow
from app.services.errors import Conflict, Invalid, NotFound

#: Every key starts with this, so a leaked key is recognisable (secret scanners, logs).
KEY_PREFIX = "planit_"
#: Characters of the key kept in clear for display: ``planit_`` and 8 random ones.
DISPLAY_PREFIX_CHARS = len(KEY_PREFIX) + 8
#: A presented key longer than this is refused without hashing it.
MAX_KEY_CHARS = 200
MAX_NAME_CHARS = 100
#: ``last_used_at`` is rewritten at most this often, so a busy key is not a write per request.
LAST_USED_RESOLUTION = dt.timedelta(minutes=1)


@dataclass(frozen=True)
class CreatedKey:
    """A new key; ``plaintext`` exists only here and is never stored."""

    id: int
    name: str
    prefix: str
    plaintext: str
    rate_limit_per_minute: int | None


def hash_key(plaintext: str) -> str:
    """SHA-256 of the key, hex (64 characters)."""
    return hashlib.sha256(plaintext.encode("utf-8")).hexdigest()


def create(session: Session, name: str, *, rate_limit_per_minute: int | None = None) -> CreatedKey:
    """Create a key named ``name``; ``rate_limit_per_minute=None`` follows the setting.

    Raises :class:`Invalid` for a bad name or limit and :class:`Conflict` when
    the name is taken (revoked keys keep their names, so a log stays readable).
    """
    name = name.strip()
    if not name or len(name) > MAX_NAME_CHARS or not name.isprintable():
        raise Invalid(f"a key's name is 1 to {MAX_NAME_CHARS} printable characters", field="name")
    if name.isdigit():
        raise Invalid("a key's name must not be a number (numbers are key ids)", field="name")
    if rate_limit_per_minute is not None and rate_limit_per_minute < 1:
        raise Invalid("the rate limit is at least 1 request per minute", field="rate_limit")
    if session.scalar(select(ApiKey.id).where(ApiKey.name == name)) is not None:
        raise Conflict(f"a key named {name!r} already exists (names stay taken after revoking)")
    plaintext = KEY_PREFIX + secrets.token_urlsafe(32)
    key = ApiKey(
        name=name,
        prefix=plaintext[:DISPLAY_PREFIX_CHARS],
        key_hash=hash_key(plaintext),
        rate_limit_per_minute=rate_limit_per_minute,
    )
    session.add(key)
    try:
        with session.begin_nested():
            session.flush()
    except IntegrityError:
        raise Conflict(f"a key named {name!r} already exists") from None
    return CreatedKey(key.id, key.name, key.prefix, plaintext, key.rate_limit_per_minute)


def list_keys(session: Session) -> list[ApiKey]:
    """Every key, revoked ones included, oldest first."""
    return list(session.scalars(select(ApiKey).order_by(ApiKey.id)))


#: The lone surrogates' range (a file name or argument that is not UTF-8 arrives as them).
_SURROGATE, _LAST = "\ud800", "\udfff"


def find(session: Session, name_or_id: str) -> ApiKey:
    """The key with this id (digits) or name; :class:`NotFound` otherwise."""
    text = name_or_id.strip()
    # No key can have a NUL (PostgreSQL refuses one as a value) or a lone surrogate (no
    # database encodes one); a name stored before names had to be printable (a tab, say)
    # is still found.
    if len(text) > MAX_NAME_CHARS or "\x00" in text or any(_SURROGATE <= c <= _LAST for c in text):
        raise NotFound(f"no API key with id or name {text!r} (see `planit keys list`)")
    by_id = text.isascii() and text.isdigit() and len(text) < 19  # "²" is a digit, not an id
    query = select(ApiKey).where(ApiKey.id == int(text) if by_id else ApiKey.name == text)
    key = session.scalar(query)
    if key is None:
        raise NotFound(f"no API key with id or name {text!r} (see `planit keys list`)")
    return key


def revoke(session: Session, name_or_id: str, *, now: dt.datetime | None = None) -> ApiKey:
    """Revoke a key at once (idempotent: an already revoked key keeps its time)."""
    key = find(session, name_or_id)
    if key.revoked_at is None:
        key.revoked_at = now or utcnow()
        session.flush()
    return key


def authenticate(
    session: Session, plaintext: str, *, now: dt.datetime | None = None
) -> ApiKey | None:
    """The unrevoked key ``plaintext`` is, or ``None``; records when it was last used."""
    if not plaintext.startswith(KEY_PREFIX) or len(plaintext) > MAX_KEY_CHARS:
        return None
    digest = hash_key(plaintext)
    key = session.scalar(select(ApiKey).where(ApiKey.key_hash == digest))
    if key is None or not hmac.compare_digest(key.key_hash, digest) or key.revoked_at is not None:
        return None
    now = now or utcnow()
    if key.last_used_at is None or now - key.last_used_at >= LAST_USED_RESOLUTION:
        key.last_used_at = now
        session.flush()
    return key
