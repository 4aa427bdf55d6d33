"""Rendered videos and published artefacts (heatmaps, drawings) under the media root."""

from __future__ import annotations

from sqlalchemy import CheckConstraint, ForeignKey, String, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from app.models.base import Base, CreatedAt


class Video(CreatedAt, Base):
    """The video of one trajectory. Frame ``i`` shows the trajectory at ``i / fps`` seconds."""

    __tablename__ = "videos"
    __table_args__ = (
        CheckConstraint("fps > 0", name="fps_positive"),
        CheckConstraint("duration_s > 0", name="duration_positive"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    trajectory_id: Mapped[str] = mapped_column(
        ForeignKey("trajectories.id", ondelete="CASCADE"), unique=True
    )
    path: Mapped[str] = mapped_column(String(500), doc="Relative to the media root.")
    poster_path: Mapped[str | None] = mapped_column(String(500))
    fps: Mapped[float]
    duration_s: Mapped[float]
    n_frames: Mapped[int]
    width: Mapped[int]
    height: Mapped[int]
    codec: Mapped[str] = mapped_column(String(16))
    size_bytes: Mapped[int]
    sha256: Mapped[str] = mapped_column(String(64))


class Artefact(CreatedAt, Base):
    """A file published for a model version: a heatmap, an edge curve, a cost map."""

    __tablename__ = "artefacts"
    __table_args__ = (UniqueConstraint("model_version_id", "kind", "key"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    model_version_id: Mapped[int | None] = mapped_column(
        ForeignKey("model_versions.id", ondelete="CASCADE"), index=True
    )
    kind: Mapped[str] = mapped_column(String(32), doc="activity_heatmap, edge_curve, cost_map…")
    key: Mapped[str] = mapped_column(String(128), doc="Activity type or environment id.")
    path: Mapped[str] = mapped_column(String(500), doc="Relative to the media root.")
    media_type: Mapped[str] = mapped_column(String(64), default="image/png")
    size_bytes: Mapped[int]
    sha256: Mapped[str] = mapped_column(String(64))
