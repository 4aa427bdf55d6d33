"""Errors a service raises for things the caller (an annotator, a researcher) can fix.

The HTTP layer maps each class to a status code; the message is shown as is, so
it says what is wrong and what to change.
"""

from __future__ import annotations


class ServiceError(Exception):
    """Base class: the request cannot be carried out as asked."""


class Unauthorized(ServiceError):
    """The caller did not say who they are (no or an unknown session token)."""


class NotFound(ServiceError):
    """A referenced thing does not exist."""


class Forbidden(ServiceError):
    """The thing exists but belongs to somebody else."""


class Conflict(ServiceError):
    """The request contradicts the stored state (already submitted, id reused)."""


class Invalid(ServiceError):
    """The request is well-formed but its content is not acceptable."""

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class RateLimited(ServiceError):
    """Too much from one caller (a rate limit or a cap): retry after ``retry_after_s``.

    The HTTP layer answers 429 with ``Retry-After``: JSON under ``/api/``, a page elsewhere.
    """

    def __init__(self, message: str, *, retry_after_s: int) -> None:
        super().__init__(message)
        self.retry_after_s = max(1, retry_after_s)
