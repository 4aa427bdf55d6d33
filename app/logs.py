"""Process-wide logging set-up, the same for the server and the worker."""

from __future__ import annotations

import logging


def configure_logging(level: str) -> None:
    """Log to stderr with timestamps at ``level`` (a logging level name)."""
    logging.basicConfig(
        level=level,
        format="%(asctime)s %(levelname)-7s %(name)s: %(message)s",
        force=True,
    )
    # Alembic narrates every step at INFO; its WARNINGs still show.
    logging.getLogger("alembic").setLevel(max(logging.WARNING, logging.getLevelName(level)))
