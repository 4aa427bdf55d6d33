"""API keys of the research API: only a hash of each key is stored."""

from __future__ import annotations

import datetime as dt

from sqlalchemy import CheckConstraint, String
from sqlalchemy.orm import Mapped, mapped_column

from app.models.base import Base, CreatedAt


class ApiKey(CreatedAt, Base):
    """One researcher's key. The plaintext is shown once at creation and never stored.

    ``key_hash`` is the SHA-256 of the whole key (hex). The key is 256 bits from
    ``secrets``, so a fast hash is enough: a slow KDF protects guessable
    passwords, and nobody can enumerate 2**256 candidates (see
    docs/api-access.md). ``prefix`` is the key's first characters, shown by
    ``planit keys list`` so an operator can tell keys apart.
    """

    __tablename__ = "api_keys"
    __table_args__ = (
        CheckConstraint(
            "rate_limit_per_minute IS NULL OR rate_limit_per_minute > 0",
            name="rate_limit_positive",
        ),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    prefix: Mapped[str] = mapped_column(String(16))
    key_hash: Mapped[str] = mapped_column(String(64), unique=True)
    rate_limit_per_minute: Mapped[int | None] = mapped_column(
        doc="Requests per minute; NULL follows PLANIT_API_KEY_RATE_LIMIT."
    )
    last_used_at: Mapped[dt.datetime | None]
    revoked_at: Mapped[dt.datetime | None]
