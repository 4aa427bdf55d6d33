"""Named admins of the dashboard: only an Argon2 hash of each password is stored."""

from __future__ import annotations

from sqlalchemy import String
from sqlalchemy.orm import Mapped, mapped_column

from app.models.base import Base, CreatedAt


class Admin(CreatedAt, Base):
    """One person who may log in at ``/admin`` (docs/admin.md).

    ``password_hash`` is an Argon2id PHC string (``$argon2id$v=19$m=…``): unlike
    an API key, a password is chosen by a person and can be guessed, so it gets
    a slow, salted hash. The name ``admin`` is reserved for ``PLANIT_ADMIN_PASSWORD``.
    """

    __tablename__ = "admins"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    password_hash: Mapped[str] = mapped_column(String(200))
