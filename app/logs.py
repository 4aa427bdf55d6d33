"""Process-wide logging set-up, the same for the server and the worker.

The access log never records a crowd platform's ids: uvicorn writes each request's
path with its query string, and :class:`RedactPlatformIds` replaces the values of
the platform parameters (``PROLIFIC_PID=…`` and the like) before any handler sees
the line.
"""

from __future__ import annotations

import logging
from urllib.parse import unquote_plus

#: Query parameters whose values the access log never shows (compared case-insensitively):
#: the platform ids of app.services.annotators.PLATFORM_PARAMS.
REDACTED_PARAMS = frozenset(
    name.lower()
    for name in (
        "PROLIFIC_PID",
        "STUDY_ID",
        "SESSION_ID",
        "worker_id",
        "workerId",
        "assignment_id",
        "assignmentId",
    )
)
REDACTED = "[redacted]"
#: uvicorn's access logger; its message's third argument is the path with the query.
ACCESS_LOGGER = "uvicorn.access"


def configure_logging(level: str) -> None:
    """Log to stderr with timestamps at ``level``, one of :data:`app.settings.LOG_LEVELS`
    (``PLANIT_LOG_LEVEL``, checked by the settings)."""
    logging.basicConfig(
        level=level,
        format="%(asctime)s %(levelname)-7s %(name)s: %(message)s",
        force=True,
    )
    # Alembic narrates every step at INFO; its WARNINGs still show.
    logging.getLogger("alembic").setLevel(max(logging.WARNING, logging.getLevelName(level)))


def redact_query(target: str) -> str:
    """``target`` (a path with its query string) with the platform ids' values replaced."""
    path, sep, query = target.partition("?")
    if not sep:
        return target
    fields = []
    for field in query.split("&"):
        name, eq, _value = field.partition("=")
        # A name may be percent-encoded (PROLIFIC%5FPID); compare it decoded.
        secret = eq and unquote_plus(name).lower() in REDACTED_PARAMS
        fields.append(f"{name}={REDACTED}" if secret else field)
    return f"{path}?{'&'.join(fields)}"


class RedactPlatformIds(logging.Filter):
    """Rewrites uvicorn's access-log record so the query string holds no platform id."""

    def filter(self, record: logging.LogRecord) -> bool:
        """Redact the record's path argument in place; never drops the record."""
        args = record.args
        if isinstance(args, tuple) and len(args) >= 3 and isinstance(args[2], str):
            record.args = (*args[:2], redact_query(args[2]), *args[3:])
        return True


def install_access_log_redaction() -> None:
    """Put :class:`RedactPlatformIds` on uvicorn's access logger (once per process)."""
    logger = logging.getLogger(ACCESS_LOGGER)
    if not any(isinstance(f, RedactPlatformIds) for f in logger.filters):
        logger.addFilter(RedactPlatformIds())
