"""Settings shared by the web service and the background worker.

Every field is read from an environment variable with the prefix ``PLANIT_``
(``PLANIT_DATABASE_URL``, ``PLANIT_MEDIA_ROOT``…) or from a ``.env`` file in the
working directory. Relative paths are relative to the working directory, which
for ``make demo`` is the repository root.
"""

from __future__ import annotations

import json
import os
import secrets
import shlex
from enum import StrEnum
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any, Literal, Self, get_args

from pydantic import Field, SecretStr, ValidationError, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict
from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError

#: Placeholder values that must never protect a deployment, compared after
#: :func:`placeholder_form` (so ``change-me``, ``Change_Me`` and ``CHANGE ME`` are ``changeme``).
PLACEHOLDER_SECRETS = frozenset({"changethis", "changeme", "secret", "planit"})

#: The shortest admin password, ``PLANIT_ADMIN_PASSWORD``'s and every named admin's
#: (people pick guessable short ones), and the longest (a longer one is refused at the
#: login form without hashing it: hashing is the cost).
ADMIN_PASSWORD_MIN_CHARS = 12
ADMIN_PASSWORD_MAX_CHARS = 1024

#: Log level names that both Python logging and uvicorn (``planit serve``) accept.
LogLevel = Literal["CRITICAL", "ERROR", "WARNING", "INFO", "DEBUG"]
LOG_LEVELS: tuple[str, ...] = get_args(LogLevel)
#: Other spellings accepted for a level (logging's own alias).
LOG_LEVEL_ALIASES = {"WARN": "WARNING"}

#: The database backends the code builds engines for (app.db).
DATABASE_BACKENDS = ("sqlite", "postgresql")

SECRET_KEY_FILE = "secret_key"


def placeholder_form(value: str) -> str:
    """``value`` lower-cased with every character but letters and digits dropped."""
    return "".join(c for c in value.lower() if c.isalnum())


class Environment(StrEnum):
    development = "development"
    test = "test"
    production = "production"


class Settings(BaseSettings):
    """The one configuration object of a PlanIt process."""

    model_config = SettingsConfigDict(
        env_prefix="PLANIT_", env_file=".env", env_file_encoding="utf-8", extra="ignore"
    )

    environment: Environment = Environment.development
    var_dir: Path = Field(
        Path("var"),
        description="Where the secret key is generated, as the file secret_key, when "
        "PLANIT_SECRET_KEY is unset; nothing else is kept there (the SQLite database is "
        "wherever PLANIT_DATABASE_URL says).",
    )
    database_url: str = Field(
        "sqlite:///var/planit.db",
        description="SQLAlchemy URL: sqlite:///FILE or postgresql+psycopg://USER@HOST/DB.",
    )
    media_root: Path = Field(Path("var/media"), description="Videos, posters and heatmaps.")
    datasets_dir: Path = Field(
        Path("var/datasets"),
        description="The only folder (and its subfolders) the admin's data page imports "
        "datasets from and exports them to.",
    )
    secret_key: SecretStr | None = Field(
        None,
        description="Signs the admin session cookies, CSRF tokens, the annotator cookie and "
        "the /explore plan grant, and keys the stored client-address hashes. Unset (or "
        "empty): generated into PLANIT_VAR_DIR/secret_key.",
    )
    admin_password: SecretStr | None = Field(
        None, description="Password of the admin dashboard's user admin; unset (or empty): none."
    )
    public_base_url: str = Field("http://127.0.0.1:8000", description="Where browsers reach us.")
    log_level: LogLevel = Field(
        "INFO",
        description="CRITICAL, ERROR, WARNING, INFO or DEBUG, any case (WARN means WARNING): "
        "the names both Python logging and uvicorn accept.",
    )

    db_pool_size: int = Field(5, ge=1, description="Database connections kept per process.")
    db_max_overflow: int = Field(10, ge=0, description="Extra database connections on bursts.")
    db_session_slots: int | None = Field(
        None,
        ge=1,
        le=1000,
        description="Requests of one server process holding a database session at once "
        "(at most pool size + overflow); unset: 2 on SQLite, 4 on PostgreSQL.",
    )
    sqlite_busy_timeout_s: float = Field(30.0, gt=0, description="SQLite wait for a lock.")

    video_width: int = Field(480, ge=64, le=1920, description="Rendered video width, pixels.")
    video_height: int = Field(360, ge=48, le=1080, description="Rendered video height, pixels.")
    video_fps: float = Field(10.0, gt=0, le=60, description="Rendered frames per second.")
    video_codec: Literal["vp9", "vp8"] = Field(
        "vp8", description="WebM codec: vp8 encodes ~7x faster than vp9 for ~6% larger files."
    )

    renderer: Literal["auto", "tiny", "egl"] = Field(
        "auto", description="pybullet renderer: tiny (CPU), egl (GPU), auto (EGL if a GPU shows)."
    )
    robot_urdf: Path | None = Field(None, description="A full PR2 URDF to render instead of ours.")

    crowd_tasks_per_session: int = Field(
        5, ge=1, le=200, description="Videos an annotator labels in one session."
    )
    crowd_labels_per_trajectory: int = Field(
        3, ge=1, le=100, description="Target labels per trajectory (K); then it leaves the pool."
    )
    crowd_gold_rate: float = Field(
        0.2, ge=0, le=1, description="Share of tasks that are gold trajectories with known answers."
    )
    crowd_assignment: Literal["balanced", "active"] = Field(
        "balanced",
        description="Which trajectory an annotator gets next: balanced (least labelled first) "
        "or active (least labels + informativeness band first, the band from the current "
        "model's scores; the same as balanced until a model has scored trajectories).",
    )
    crowd_reservation_s: float = Field(
        1200.0, gt=0, description="How long a handed-out task waits for its labels."
    )
    crowd_max_segments: int = Field(
        100, ge=1, le=1000, description="Most segments one submission may hold."
    )
    crowd_completion_url: str | None = Field(
        None,
        description="Where a finished annotator is sent; {code} is the completion code "
        "(Prolific: https://app.prolific.com/submissions/complete?cc={code}).",
    )
    crowd_active_method: Literal["committee", "coverage"] = Field(
        "coverage",
        description="Informativeness under active assignment: coverage (closeness to "
        "activities of types and rooms with few labels) or committee (bootstrap EM fits' "
        "disagreement on cost ranks, plus coverage) (docs/active.md).",
    )
    crowd_active_bands: int = Field(
        3,
        ge=1,
        le=100,
        description="Quantile bands of informativeness; band b is handed out as if it had b "
        "more labels (docs/active.md).",
    )
    crowd_active_committee: int = Field(
        4, ge=2, le=50, description="Committee members (bootstrap EM fits) per learn."
    )
    max_request_bytes: int = Field(
        1_048_576, ge=1024, description="Largest request body accepted, bytes (413 above)."
    )

    learn_waypoints_per_segment: int = Field(
        10, ge=1, le=1000, description="k: waypoints taken from each bad segment."
    )
    learn_min_new_labels: int = Field(
        1, ge=1, description="New label submissions that make the current model stale."
    )
    learn_delay_s: float = Field(
        5.0, ge=0, description="A learn waits this long after the label that asked for it."
    )
    learn_restarts: int = Field(3, ge=1, le=50, description="EM starts (the first warm).")
    learn_background: bool = Field(
        True,
        description="Fit a uniform background component that absorbs unexplained bad labels "
        "(beyond the paper; measured better, docs/evaluation.md).",
    )
    learn_max_iter: int = Field(200, ge=1, description="Most EM iterations per start.")
    learn_presence: bool = Field(
        True,
        description="Give every person a close-proximity 'presence' component too "
        "(beyond the paper; measured better on the out-of-family crowd, docs/learning.md).",
    )
    learn_corridor: bool = Field(
        False,
        description="Give the at-a-distance activities a corridor term, a Gaussian on the "
        "offset from the human-target line (beyond the paper; docs/learning.md).",
    )
    learn_planar_distance: bool = Field(
        True,
        description="Read the close-proximity terms as densities in the plane, "
        "VM · N(r) / r (beyond the paper; without it EM pushes their distance means out to "
        "cover the room; docs/learning.md).",
    )
    learn_exposure: bool = Field(
        True,
        description="Refit as rates over where the crowd saw the robot go, marked or not "
        "(beyond the paper; planit.affordance.exposure, and planit.manipulation.exposure for "
        "the manipulation model; measured better on both simulated crowds of each, "
        "docs/learning.md, docs/manipulation.md).",
    )
    learn_prior_strength: float = Field(
        10.0,
        ge=0,
        le=10_000,
        description="MAP-EM: weight of the weak priors in pseudo-waypoints per activity type "
        "(0: the paper's maximum likelihood; docs/learning.md).",
    )
    learn_reliability_weights: bool = Field(
        False,
        description="Weight each annotator's waypoints by their reliability: gold agreement "
        "where they have gold scores, agreement with the others otherwise, 0.5 if neither "
        "(docs/learning.md).",
    )

    learn_publish_rooms: int = Field(
        24,
        ge=0,
        le=100_000,
        description="Room cost maps a learn draws (the most recently labelled rooms first); "
        "the others are drawn on first request and kept (docs/learning.md).",
    )

    api_reads_open: bool = Field(
        True,
        description="Research API reads need no key (a key, if sent, must be valid); "
        "false: every read needs one.",
    )
    api_key_rate_limit: int = Field(
        600, ge=1, le=1_000_000, description="Requests per minute of a key created without one."
    )
    api_anonymous_rate_limit: int = Field(
        120,
        ge=1,
        le=1_000_000,
        description="Requests per minute per client address: keyless reads, wrong keys and "
        "the /models pages.",
    )
    rate_limits: bool = Field(
        True,
        description="Every rate limit and the per-address reservation cap; off (false) only "
        "for load benchmarks from one address.",
    )
    crowd_starts_per_minute: int = Field(
        30, ge=1, le=1_000_000, description="Labeling-session starts per minute per client address."
    )
    crowd_handouts_per_minute: int = Field(
        60,
        ge=1,
        le=1_000_000,
        description="Task hand-outs (progress, the labeling page, finishing early) per minute "
        "per labeling session.",
    )
    crowd_submissions_per_minute: int = Field(
        30, ge=1, le=1_000_000, description="Label submissions per minute per labeling session."
    )
    crowd_address_requests_per_minute: int = Field(
        600,
        ge=1,
        le=1_000_000,
        description="Hand-outs, finishes, submissions and the crowd's entry and done pages "
        "together per minute per client address.",
    )
    crowd_max_reservations_per_address: int = Field(
        20,
        ge=0,
        le=1_000_000,
        description="Live reservations held by sessions started from one client address; "
        "0: no cap.",
    )
    cors_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Browser origins allowed to call the API (comma-separated or a JSON list); "
        "empty: no CORS headers.",
    )

    job_lease_s: float = Field(30.0, gt=0, description="How long a claimed job stays ours.")
    job_poll_s: float = Field(1.0, gt=0, description="Worker sleep when no job is ready.")
    job_backoff_base_s: float = Field(2.0, ge=0, description="Retry delay, doubled per attempt.")
    job_backoff_max_s: float = Field(300.0, ge=0, description="Longest retry delay.")

    @field_validator("secret_key", "admin_password", mode="before")
    @classmethod
    def _empty_is_unset(cls, value: Any) -> Any:
        """An empty or blank secret (``PLANIT_ADMIN_PASSWORD=``) counts as unset."""
        text = value.get_secret_value() if isinstance(value, SecretStr) else value
        if isinstance(text, str) and not text.strip():
            return None
        return value

    @field_validator("admin_password")
    @classmethod
    def _long_enough(cls, value: SecretStr | None) -> SecretStr | None:
        """The rule every named admin's password follows (``planit admins create``)."""
        length = 0 if value is None else len(value.get_secret_value())
        if value is not None and not ADMIN_PASSWORD_MIN_CHARS <= length <= ADMIN_PASSWORD_MAX_CHARS:
            raise ValueError(
                f"must be {ADMIN_PASSWORD_MIN_CHARS} to {ADMIN_PASSWORD_MAX_CHARS} characters, "
                "as every admin's password (for example `openssl rand -base64 18`)"
            )
        return value

    @field_validator("database_url")
    @classmethod
    def _use_psycopg3(cls, url: str) -> str:
        """Route bare PostgreSQL URLs to psycopg 3, the only driver we install; refuse
        anything SQLAlchemy cannot parse or whose backend is neither SQLite nor PostgreSQL."""
        for prefix in ("postgres://", "postgresql://"):
            if url.startswith(prefix):
                url = "postgresql+psycopg://" + url[len(prefix) :]
                break
        try:
            backend = make_url(url).get_backend_name()
        except (ArgumentError, ValueError):  # ValueError: a port that is not a number
            raise ValueError(
                "not a SQLAlchemy URL (sqlite:///FILE or postgresql+psycopg://USER@HOST/DB)"
            ) from None
        if backend not in DATABASE_BACKENDS:
            raise ValueError(f"backend {backend!r} is neither sqlite nor postgresql")
        return url

    @field_validator("cors_origins", mode="before")
    @classmethod
    def _split_origins(cls, value: Any) -> Any:
        """``a,b`` or ``["a", "b"]`` from the environment; origins have no trailing slash."""
        if isinstance(value, str):
            text = value.strip()
            parsed = json.loads(text) if text.startswith("[") else text.split(",")
            value = parsed
        if isinstance(value, list):
            return [str(o).strip().rstrip("/") for o in value if str(o).strip()]
        return value

    @field_validator("log_level", mode="before")
    @classmethod
    def _known_log_level(cls, level: Any) -> Any:
        """Upper-cased and checked here, so a bad name is the one-line settings error and
        not a traceback from logging or (``planit serve``) uvicorn."""
        if not isinstance(level, str):
            return level
        name = level.strip().upper()
        name = LOG_LEVEL_ALIASES.get(name, name)
        if name not in LOG_LEVELS:
            raise ValueError(f"must be one of {', '.join(LOG_LEVELS)} (any case; WARN is WARNING)")
        return name

    @model_validator(mode="after")
    def _refuse_placeholders(self) -> Self:
        if self.environment is Environment.development:
            return self
        for name in ("secret_key", "admin_password"):
            value: SecretStr | None = getattr(self, name)
            if (
                value is not None
                and placeholder_form(value.get_secret_value()) in PLACEHOLDER_SECRETS
            ):
                raise ValueError(
                    f"PLANIT_{name.upper()} is a known placeholder; set a real value "
                    f"(for example `python -c 'import secrets; print(secrets.token_urlsafe())'`)"
                )
        return self

    @property
    def secure_cookies(self) -> bool:
        """Whether cookies are ``Secure``: when browsers reach us over https."""
        return self.public_base_url.startswith("https://")

    @property
    def is_sqlite(self) -> bool:
        return self.database_url.startswith("sqlite")

    def resolved_secret_key(self) -> str:
        """The configured secret key, or (unset or empty) the one generated into ``var_dir``
        on first use."""
        if self.secret_key is not None:
            return self.secret_key.get_secret_value()
        path = self.var_dir / SECRET_KEY_FILE
        if path.exists():
            return path.read_text().strip()
        self.var_dir.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{SECRET_KEY_FILE}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
        tmp.write_text(secrets.token_urlsafe(32) + "\n")
        tmp.chmod(0o600)
        try:
            # link() refuses to overwrite, so when the server and the worker start
            # together exactly one key wins and both read it back.
            os.link(tmp, path)
        except FileExistsError:
            pass
        finally:
            tmp.unlink()
        return path.read_text().strip()


#: How much of a bad value :func:`describe_invalid` repeats.
MAX_SHOWN_VALUE = 80


def describe_invalid(exc: ValidationError) -> str:
    """One line for a person: each bad setting's variable, its value and the rule it breaks,
    e.g. ``PLANIT_CROWD_LABELS_PER_TRAJECTORY=1000000: input should be less than or equal
    to 100``. Values of secrets, and the password in a database URL, are not repeated."""
    parts: list[str] = []
    for error in exc.errors(include_url=False):
        rule = str(error["msg"]).removeprefix("Value error, ")
        if rule[1:2].islower():  # "Input should…", not "PLANIT_…"
            rule = rule[:1].lower() + rule[1:]
        loc = error.get("loc") or ()
        name = str(loc[0]) if loc else ""
        field = Settings.model_fields.get(name)
        if field is None:  # a rule on several settings; its message names them
            parts.append(rule)
            continue
        if "SecretStr" in str(field.annotation):
            shown = "(hidden)"
        else:
            value = error.get("input")
            text = value if isinstance(value, str) else json.dumps(value, default=str)
            if name == "database_url":
                text = shown_database_url(text)
            if len(text) > MAX_SHOWN_VALUE:
                text = text[:MAX_SHOWN_VALUE] + "…"
            shown = text if text == UNSHOWN_URL else shlex.quote(text)
        parts.append(f"PLANIT_{name.upper()}={shown}: {rule}")
    return "invalid setting: " + "; ".join(parts)


#: What an error shows instead of a database URL that does not parse (it may hold a
#: password in any of the forms libpq and SQLAlchemy read).
UNSHOWN_URL = "(hidden: it does not parse as a URL, so a password may be anywhere in it)"


def shown_database_url(url: str) -> str:
    """``url`` as a person may see it: its password (in the authority or as a query
    parameter whose name holds "pass") as ``***``; :data:`UNSHOWN_URL` if it does not
    parse."""
    try:
        parsed = make_url(url)
    except (ArgumentError, ValueError):
        return UNSHOWN_URL
    if parsed.query:
        parsed = parsed.set(
            query={k: ("***" if "pass" in k.lower() else v) for k, v in parsed.query.items()}
        )
    return parsed.render_as_string(hide_password=True)


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """Settings of this process, read once from the environment."""
    return Settings()
