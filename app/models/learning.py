"""Learned model versions; exactly one may be current."""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import ForeignKey, Index, text
from sqlalchemy.orm import Mapped, mapped_column

from app.models.base import Base, CreatedAt, JSONDoc


class ModelVersion(CreatedAt, Base):
    """The parameters of one EM fit, with the bookkeeping needed to trust it.

    A version is inserted once per ``learn`` job (``job_id`` is unique), published
    after its heatmaps are written, and only then made current. The partial
    unique index keeps "one current model" true in the database itself.
    """

    __tablename__ = "model_versions"
    __table_args__ = (
        Index(
            "uq_model_versions_current",
            "is_current",
            unique=True,
            postgresql_where=text("is_current"),
            sqlite_where=text("is_current"),
        ),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    job_id: Mapped[int | None] = mapped_column(
        ForeignKey("jobs.id", ondelete="SET NULL"), unique=True
    )
    schema_version: Mapped[int] = mapped_column(doc="Version of the parameters' JSON layout.")
    parameters: Mapped[dict[str, Any]] = mapped_column(JSONDoc)
    log_likelihood_trace: Mapped[list[float]] = mapped_column(JSONDoc)
    n_iter: Mapped[int]
    converged: Mapped[bool]
    n_labels: Mapped[int] = mapped_column(doc="Label submissions used.")
    n_waypoints: Mapped[int]
    n_annotators: Mapped[int]
    last_submission_id: Mapped[int | None] = mapped_column(
        doc="Submissions with a larger id arrived after this fit."
    )
    fit_seconds: Mapped[float]
    is_current: Mapped[bool] = mapped_column(default=False)
    published_at: Mapped[dt.datetime | None]
    learn_settings: Mapped[dict[str, Any] | None] = mapped_column(
        JSONDoc, doc="The learning settings this fit ran with (PLANIT_LEARN_*)."
    )
    evaluation: Mapped[dict[str, Any] | None] = mapped_column(
        JSONDoc, doc="Metrics of this version, once an evaluate_model job has run."
    )
    evaluated_at: Mapped[dt.datetime | None]


class ModelVersionAnnotator(Base):
    """One annotator whose labels a model version learned from, and how many.

    Bans and exclusions change later; this records what the fit actually used.
    """

    __tablename__ = "model_version_annotators"

    model_version_id: Mapped[int] = mapped_column(
        ForeignKey("model_versions.id", ondelete="CASCADE"), primary_key=True
    )
    annotator_id: Mapped[int] = mapped_column(
        ForeignKey("annotators.id", ondelete="CASCADE"), primary_key=True, index=True
    )
    n_labels: Mapped[int] = mapped_column(doc="Label submissions of theirs in the fit.")
    weight: Mapped[float] = mapped_column(
        default=1.0, doc="Weight of their waypoints in the fit (1 unless reliability-weighted)."
    )


class TrajectoryInformativeness(Base):
    """What labelling a trajectory would teach a model version (docs/active.md).

    Written by the learn job for every trajectory with a video when the version is
    made current; ``band`` is the score's quantile band (0 the most informative),
    copied to ``trajectory_loads.band`` for the active hand-out.
    """

    __tablename__ = "trajectory_informativeness"

    model_version_id: Mapped[int] = mapped_column(
        ForeignKey("model_versions.id", ondelete="CASCADE"), primary_key=True
    )
    trajectory_id: Mapped[str] = mapped_column(
        ForeignKey("trajectories.id", ondelete="CASCADE"), primary_key=True
    )
    score: Mapped[float]
    band: Mapped[int]
