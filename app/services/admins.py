"""Named admins of the dashboard: create, list, remove, verify a password.

Passwords are hashed with Argon2id (argon2-cffi's defaults: 64 MiB, 3 passes),
salted per admin. ``verify`` hashes even for an unknown name, so the time an
answer takes does not say which names exist. The name ``admin`` is reserved for
the operator's ``PLANIT_ADMIN_PASSWORD`` (see :mod:`app.api.admin_auth`).

Services flush and never commit; the caller owns the transaction.
"""

from __future__ import annotations

from functools import cache

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.models import Admin
from app.services.errors import Conflict, Invalid, NotFound
from app.settings import ADMIN_PASSWORD_MAX_CHARS, ADMIN_PASSWORD_MIN_CHARS

#: The name of the admin whose password is ``PLANIT_ADMIN_PASSWORD``; no row may take it.
ENV_ADMIN_NAME = "admin"
MAX_NAME_CHARS = 100
#: A named admin's password is at least this long, as ``PLANIT_ADMIN_PASSWORD`` is.
MIN_PASSWORD_CHARS = ADMIN_PASSWORD_MIN_CHARS
#: A presented password longer than this is refused without hashing it (hashing is the cost).
MAX_PASSWORD_CHARS = ADMIN_PASSWORD_MAX_CHARS

hasher = PasswordHasher()


@cache
def dummy_hash() -> str:
    """The hash verified against when the name is unknown, so a miss costs the time a hit
    does (the login route's ``admin`` without ``PLANIT_ADMIN_PASSWORD`` uses it too)."""
    return hasher.hash("not the password of anyone")


def hash_password(password: str) -> str:
    """An Argon2id PHC string of ``password`` (a fresh salt each call)."""
    return hasher.hash(password)


def password_matches(password_hash: str, password: str) -> bool:
    """Whether ``password`` is the one ``password_hash`` was made from (constant-time)."""
    if len(password) > MAX_PASSWORD_CHARS:
        return False
    try:
        return hasher.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False


def _valid_name(name: str) -> str:
    name = name.strip()
    if not name or len(name) > MAX_NAME_CHARS or not name.isprintable():
        raise Invalid(
            f"an admin's name is 1 to {MAX_NAME_CHARS} printable characters", field="name"
        )
    if name == ENV_ADMIN_NAME:
        raise Invalid(
            f"{ENV_ADMIN_NAME!r} is PLANIT_ADMIN_PASSWORD's admin; pick another", field="name"
        )
    return name


def create(session: Session, name: str, password: str) -> Admin:
    """Add an admin; :class:`Invalid` for a bad name or password, :class:`Conflict` if taken."""
    name = _valid_name(name)
    if not MIN_PASSWORD_CHARS <= len(password) <= MAX_PASSWORD_CHARS:
        raise Invalid(
            f"a password is {MIN_PASSWORD_CHARS} to {MAX_PASSWORD_CHARS} characters",
            field="password",
        )
    try:
        password.encode("utf-8")
    except UnicodeEncodeError:  # surrogates: bytes a C-locale terminal could not decode
        raise Invalid("a password is UTF-8 text", field="password") from None
    if session.scalar(select(Admin.id).where(Admin.name == name)) is not None:
        raise Conflict(f"an admin named {name!r} already exists")
    admin = Admin(name=name, password_hash=hash_password(password))
    session.add(admin)
    try:
        with session.begin_nested():
            session.flush()
    except IntegrityError:
        raise Conflict(f"an admin named {name!r} already exists") from None
    return admin


def list_admins(session: Session) -> list[Admin]:
    """Every named admin, oldest first (the env admin is not a row)."""
    return list(session.scalars(select(Admin).order_by(Admin.id)))


def find(session: Session, name: str) -> Admin | None:
    """The named admin called ``name``, or ``None`` (also for a name no admin can have: too
    long, or with a control character, which PostgreSQL would refuse as a value)."""
    name = name.strip()
    if len(name) > MAX_NAME_CHARS or not name.isprintable():
        return None
    return session.scalar(select(Admin).where(Admin.name == name))


def remove(session: Session, name: str) -> None:
    """Delete the admin called ``name`` (their sessions end at their next request)."""
    admin = find(session, name)
    if admin is None:
        raise NotFound(f"no admin named {name.strip()!r} (see `planit admins list`)")
    session.delete(admin)
    session.flush()


def verify(session: Session, name: str, password: str) -> Admin | None:
    """The named admin if ``password`` is theirs, else ``None`` (the same work either way)."""
    admin = find(session, name)
    if admin is None:
        password_matches(dummy_hash(), password)
        return None
    return admin if password_matches(admin.password_hash, password) else None
