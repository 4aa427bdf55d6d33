"""The FastAPI application factory."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

import anyio
from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.staticfiles import StaticFiles

from app.api import (
    costs,
    crowd,
    docs,
    environments,
    exports,
    health,
    heatmaps,
    knowledge_graph,
    labels,
    manipulation,
    models,
    plans,
)
from app.api.errors import install_error_handlers
from app.api.openapi import install_error_responses
from app.db import build_engine, build_session_factory, missing_sqlite_file
from app.logs import install_access_log_redaction
from app.middleware import BodySizeLimit, SecurityHeaders
from app.migrate import SchemaState, head_revision, schema_status
from app.pages import admin as admin_pages
from app.pages import admin_annotators as admin_annotator_pages
from app.pages import admin_auth as admin_auth_pages
from app.pages import admin_data as admin_data_pages
from app.pages import admin_envs as admin_env_pages
from app.pages import admin_keys as admin_key_pages
from app.pages import admin_models as admin_model_pages
from app.pages import admin_scenes as admin_scene_pages
from app.pages import admin_trajectories as admin_trajectory_pages
from app.pages import crowd as crowd_pages
from app.pages import explore as explore_pages
from app.pages import models as model_pages
from app.ratelimit import RateLimiter
from app.schemas.errors import COMMON_RESPONSES
from app.settings import Settings, get_settings
from app.web import asset_dir

log = logging.getLogger("planit.app")


class DatabaseNotReady(RuntimeError):
    """The database is not at the revision this code expects; the message says what to run."""


def refuse_missing_database(settings: Settings) -> None:
    """Raise :class:`DatabaseNotReady` if the database is a SQLite file that does not
    exist, before anything opens (and so creates) it: a mistyped path is named, not
    made."""
    missing = missing_sqlite_file(settings.database_url)
    if missing is not None:
        raise DatabaseNotReady(
            f"there is no database at {missing}: run `planit db upgrade` to create it, "
            "or point PLANIT_DATABASE_URL at the one you meant"
        )


def check_database(settings: Settings) -> str:
    """Refuse a missing, un-migrated or newer-than-code database; return the current
    revision."""
    refuse_missing_database(settings)
    engine = build_engine(settings, name="planit-check")
    try:
        status = schema_status(engine)
    finally:
        engine.dispose()
    if status.state is not SchemaState.current:
        raise DatabaseNotReady(status.message)
    return status.code_revision


#: PostgreSQL: a request's statement is cancelled after this many seconds (503, not a hang).
API_STATEMENT_TIMEOUT_S = 30.0

#: Worker threads kept free for requests beyond those holding database sessions.
SPARE_THREADS = 16


#: Requests of one server process holding a database session at once, unless
#: ``PLANIT_DB_SESSION_SLOTS`` says otherwise. A process runs Python one thread at
#: a time (the GIL): requests beyond a few only queue, and their threads' work takes
#: the GIL from the one whose transaction holds the locks. On SQLite every
#: transaction is a writer (``BEGIN IMMEDIATE``), so two suffice (one writing, one
#: ready); on PostgreSQL a few overlap their waits on the server. Measured at 200
#: annotators (docs/load.md): SQLite 7.1 ms of server CPU per label with 15 slots,
#: 5.7 ms with 2; PostgreSQL ``--workers 2`` 123 labels/s with 15, 170 with 4.
SQLITE_SESSION_SLOTS = 2
POSTGRESQL_SESSION_SLOTS = 4


def database_slots(settings: Settings) -> anyio.CapacityLimiter:
    """Requests allowed to hold a database session at once: ``db_session_slots`` (by
    default :data:`SQLITE_SESSION_SLOTS` or :data:`POSTGRESQL_SESSION_SLOTS`), at
    most one per pooled connection.

    The thread pool is grown, if need be, to leave ``SPARE_THREADS`` beyond
    them, which is what lets the request holding a lock always get a thread
    (see :mod:`app.api.deps`). Connections beyond the slots stay for what opens a
    session of its own while its request holds one (API-key checks). Call from
    inside the event loop.
    """
    default = SQLITE_SESSION_SLOTS if settings.is_sqlite else POSTGRESQL_SESSION_SLOTS
    wanted = settings.db_session_slots or default
    n = min(wanted, settings.db_pool_size + settings.db_max_overflow)
    threads = anyio.to_thread.current_default_thread_limiter()
    threads.total_tokens = max(threads.total_tokens, n + SPARE_THREADS)
    return anyio.CapacityLimiter(n)


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the app; the engine is created in the lifespan, once per process."""
    settings = settings or get_settings()
    install_access_log_redaction()  # every server process builds the app, so each redacts

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        try:
            refuse_missing_database(settings)
        except DatabaseNotReady as exc:
            log.error("refusing to start: %s", exc)
            raise
        engine = build_engine(
            settings, name="planit-api", statement_timeout_s=API_STATEMENT_TIMEOUT_S
        )
        try:
            status = schema_status(engine)
            if status.state is not SchemaState.current:
                log.error("refusing to start: %s", status.message)
                raise DatabaseNotReady(status.message)
            app.state.engine = engine
            app.state.session_factory = build_session_factory(engine)
            app.state.db_slots = database_slots(settings)
            app.state.sqlite_turn = anyio.Lock()  # app.api.deps._sqlite_turn
            app.state.head_revision = status.code_revision
            settings.resolved_secret_key()
            # /media is a StaticFiles mount: a missing directory would make every
            # request under it a 500 until the first video or heatmap is written.
            settings.media_root.mkdir(parents=True, exist_ok=True)
            log.info("serving %s at revision %s", engine.url.render_as_string(), head_revision())
            yield
        finally:
            engine.dispose()

    app = FastAPI(
        title="PlanIt",
        summary="Crowdsourced planning affordances for robots moving among people.",
        version="0.1.0",
        lifespan=lifespan,
        responses=COMMON_RESPONSES,
        docs_url=None,  # app.api.docs serves /docs and /redoc from our own static files
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.rate_limiter = RateLimiter()
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_request_bytes)
    app.add_middleware(SecurityHeaders)  # outside BodySizeLimit: a 413 carries them too
    if settings.cors_origins:
        # Added last, so it is outermost: even a 413 or a 429 carries the CORS headers.
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST", "OPTIONS"],
            allow_headers=["Authorization", "Content-Type"],
            expose_headers=["Retry-After", "Content-Disposition"],
            max_age=600,
        )
    install_error_handlers(app)
    install_error_responses(app)
    app.include_router(health.router)
    app.include_router(crowd.router)
    app.include_router(labels.router)
    app.include_router(models.router)
    # The researchers' read API (docs/api.md).
    app.include_router(environments.router)
    app.include_router(costs.router)
    app.include_router(manipulation.router)
    app.include_router(heatmaps.router)
    app.include_router(heatmaps.media_router)  # before the /media mount below
    app.include_router(knowledge_graph.router)
    app.include_router(plans.router)
    app.include_router(exports.router)
    app.include_router(docs.router)
    app.include_router(crowd_pages.router)
    app.include_router(model_pages.router)
    app.include_router(explore_pages.router)
    app.include_router(admin_pages.router)
    app.include_router(admin_model_pages.router)
    app.include_router(admin_annotator_pages.router)
    app.include_router(admin_env_pages.router)
    app.include_router(admin_scene_pages.router)
    app.include_router(admin_data_pages.router)
    app.include_router(admin_key_pages.router)
    app.include_router(admin_trajectory_pages.router)
    app.include_router(admin_auth_pages.router)
    # The pages' CSS and JS: served by us, so no request leaves the origin.
    app.mount("/static", StaticFiles(directory=asset_dir("static")), name="static")
    # Videos, posters and heatmaps; Starlette's FileResponse answers Range requests.
    app.mount("/media", StaticFiles(directory=settings.media_root, check_dir=False), name="media")
    return app
