"""Annotators, their labeling sessions, the tasks handed to them and what they submit."""

from __future__ import annotations

import datetime as dt

from sqlalchemy import (
    BigInteger,
    CheckConstraint,
    ForeignKey,
    Index,
    String,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column, relationship

from app.models.base import Base, CreatedAt
from app.models.enums import (
    AnnotatorSource,
    AssignmentStatus,
    LabelSource,
    SegmentLabel,
    SessionStatus,
    enum_column,
)


class Annotator(CreatedAt, Base):
    """A person (or a simulated one) who labels videos.

    ``external_id`` is whatever identified them on arrival (a cookie id, a
    Prolific PID); it is stored for attribution and trusted for nothing else.
    """

    __tablename__ = "annotators"
    __table_args__ = (UniqueConstraint("source", "external_id"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    source: Mapped[AnnotatorSource] = mapped_column(
        enum_column(AnnotatorSource, "annotator_source")
    )
    external_id: Mapped[str] = mapped_column(String(200))
    reliability: Mapped[float | None] = mapped_column(doc="Agreement with gold tasks, 0..1.")
    n_gold_scored: Mapped[int] = mapped_column(default=0)
    last_seen_at: Mapped[dt.datetime | None]
    banned_at: Mapped[dt.datetime | None] = mapped_column(
        doc="Set by an admin: no new tasks, labels left out of learning (never deleted)."
    )
    banned_by: Mapped[str | None] = mapped_column(String(100), doc="The admin who banned them.")


class LabelingSession(CreatedAt, Base):
    """One visit of an annotator: consent, N tasks, a completion code."""

    __tablename__ = "labeling_sessions"

    id: Mapped[int] = mapped_column(primary_key=True)
    annotator_id: Mapped[int] = mapped_column(
        ForeignKey("annotators.id", ondelete="CASCADE"), index=True
    )
    status: Mapped[SessionStatus] = mapped_column(
        enum_column(SessionStatus, "session_status"), default=SessionStatus.active
    )
    n_tasks: Mapped[int]
    token_hash: Mapped[str | None] = mapped_column(
        String(64),
        unique=True,
        index=True,
        doc="sha256 of the browser's session token; the token itself is never stored.",
    )
    address_hash: Mapped[str | None] = mapped_column(
        String(64),
        index=True,
        doc="HMAC-SHA256 (keyed by the secret key) of the client address the session started "
        "from, to cap live reservations per address; the address itself is never stored.",
    )
    study_id: Mapped[str | None] = mapped_column(String(200), doc="Platform study id, if any.")
    platform_session_id: Mapped[str | None] = mapped_column(String(200))
    platform_assignment_id: Mapped[str | None] = mapped_column(String(200))
    consented_at: Mapped[dt.datetime]
    completion_code: Mapped[str | None] = mapped_column(String(32))
    completed_at: Mapped[dt.datetime | None]


class Assignment(Base):
    """A trajectory reserved for an annotator until ``expires_at`` or submission."""

    __tablename__ = "assignments"
    __table_args__ = (
        # Next task: how many live assignments each trajectory already has.
        Index("ix_assignments_trajectory_status", "trajectory_id", "status"),
        # Has this annotator seen this trajectory?
        Index("ix_assignments_annotator_trajectory", "annotator_id", "trajectory_id"),
        # Expiring abandoned reservations.
        Index("ix_assignments_status_expires", "status", "expires_at"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(
        ForeignKey("labeling_sessions.id", ondelete="CASCADE"), index=True
    )
    annotator_id: Mapped[int] = mapped_column(ForeignKey("annotators.id", ondelete="CASCADE"))
    trajectory_id: Mapped[str] = mapped_column(ForeignKey("trajectories.id", ondelete="CASCADE"))
    position: Mapped[int] = mapped_column(doc="0-based index of this task in its session.")
    is_gold: Mapped[bool] = mapped_column(default=False)
    status: Mapped[AssignmentStatus] = mapped_column(
        enum_column(AssignmentStatus, "assignment_status"), default=AssignmentStatus.reserved
    )
    reserved_at: Mapped[dt.datetime]
    expires_at: Mapped[dt.datetime]
    submitted_at: Mapped[dt.datetime | None]


class GoldSegment(CreatedAt, Base):
    """An expert's reference segment on a gold trajectory, to score annotators against."""

    __tablename__ = "gold_segments"
    __table_args__ = (CheckConstraint("start_s >= 0 AND start_s < end_s", name="ordered"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    trajectory_id: Mapped[str] = mapped_column(
        ForeignKey("trajectories.id", ondelete="CASCADE"), index=True
    )
    start_s: Mapped[float]
    end_s: Mapped[float]
    label: Mapped[SegmentLabel] = mapped_column(enum_column(SegmentLabel, "gold_label"))
    created_by: Mapped[str | None] = mapped_column(
        String(100), doc="The admin who labelled it (None: the CLI or an import)."
    )


class LabelSubmission(CreatedAt, Base):
    """One submitted answer: all of its segments are stored together, or none.

    ``client_submission_id`` is generated by the client, so a retried request
    finds the first one instead of storing a duplicate. ``learned_in`` is the
    model version that first learned from it: set when that version is made
    current, on exactly what its snapshot took. "New labels" are the learnable
    submissions without it; ids are no watermark (PostgreSQL allocates them at
    insert, not at commit).
    """

    __tablename__ = "label_submissions"

    id: Mapped[int] = mapped_column(primary_key=True)
    client_submission_id: Mapped[str] = mapped_column(String(64), unique=True)
    assignment_id: Mapped[int | None] = mapped_column(
        ForeignKey("assignments.id", ondelete="SET NULL"), unique=True
    )
    annotator_id: Mapped[int] = mapped_column(
        ForeignKey("annotators.id", ondelete="CASCADE"), index=True
    )
    trajectory_id: Mapped[str] = mapped_column(
        ForeignKey("trajectories.id", ondelete="CASCADE"), index=True
    )
    source: Mapped[LabelSource] = mapped_column(
        enum_column(LabelSource, "label_source"), default=LabelSource.crowd
    )
    excluded: Mapped[bool] = mapped_column(default=False, doc="Left out of learning by an admin.")
    gold_agreement: Mapped[float | None] = mapped_column(
        doc="On a gold task: agreement with the expert's segments, 0..1."
    )
    learned_in: Mapped[int | None] = mapped_column(
        ForeignKey("model_versions.id", ondelete="SET NULL"),
        index=True,
        doc="The model version that first learned from it (None: no published model yet).",
    )

    segments: Mapped[list[LabelSegment]] = relationship(
        back_populates="submission",
        cascade="all, delete-orphan",
        passive_deletes=True,
        order_by="LabelSegment.start_s",
    )


class LabelSegment(Base):
    """A stretch ``[start_s, end_s)`` of a video with its label; time in seconds."""

    __tablename__ = "label_segments"
    __table_args__ = (CheckConstraint("start_s >= 0 AND start_s < end_s", name="ordered"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    submission_id: Mapped[int] = mapped_column(
        ForeignKey("label_submissions.id", ondelete="CASCADE"), index=True
    )
    start_s: Mapped[float]
    end_s: Mapped[float]
    label: Mapped[SegmentLabel] = mapped_column(enum_column(SegmentLabel, "segment_label"))

    submission: Mapped[LabelSubmission] = relationship(back_populates="segments")


class TrajectoryLoad(Base):
    """A trajectory's hand-out state, kept by database triggers (migration 0007).

    ``load`` is its crowd labels (submissions not excluded, source crowd) plus
    its reservations in flight (status reserved); ``is_gold`` and ``has_video``
    mirror its gold segments and video row; ``rank`` is the fixed pseudo-random
    tie order (:func:`app.db.trajectory_rank`). Triggers on trajectories,
    assignments, label_submissions, videos and gold_segments update the row in
    the writer's own transaction, so every writer (services, imports, raw SQL)
    keeps it exact. The hand-out reads it in index order (docs/crowd.md).
    """

    __tablename__ = "trajectory_loads"
    __table_args__ = (Index("ix_trajectory_loads_handout", "has_video", "is_gold", "load", "rank"),)

    trajectory_id: Mapped[str] = mapped_column(
        ForeignKey("trajectories.id", ondelete="CASCADE"), primary_key=True
    )
    load: Mapped[int] = mapped_column(default=0)
    is_gold: Mapped[bool] = mapped_column(default=False)
    has_video: Mapped[bool] = mapped_column(default=False)
    rank: Mapped[int] = mapped_column(BigInteger)
    band: Mapped[int] = mapped_column(
        default=0,
        server_default="0",
        doc="Informativeness band under the current model, 0 the most informative "
        "(app.services.informativeness); 0 for every trajectory until a model has scored "
        "them. The active hand-out orders by load + band (migration 0010).",
    )


#: The active hand-out's order (``PLANIT_CROWD_ASSIGNMENT=active``, docs/crowd.md): least
#: ``load + band`` first, ties by ``rank``, read in index order like the balanced one.
Index(
    "ix_trajectory_loads_active",
    TrajectoryLoad.has_video,
    TrajectoryLoad.is_gold,
    TrajectoryLoad.load + TrajectoryLoad.band,
    TrajectoryLoad.rank,
)
