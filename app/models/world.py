"""Rooms and the robot trajectories sampled through them."""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import CheckConstraint, ForeignKey, String, Text
from sqlalchemy.orm import Mapped, mapped_column, relationship

from app.models.base import Base, CreatedAt, JSONDoc
from app.models.enums import EnvironmentCategory, enum_column

#: Dataset ids (``bedroom-0007``, ``bedroom-0007-t03``) are stable across export and import.
DATASET_ID = String(64)


class Environment(CreatedAt, Base):
    """One room: its full spec (objects, humans, activities) as a JSON document."""

    __tablename__ = "environments"

    id: Mapped[str] = mapped_column(DATASET_ID, primary_key=True)
    category: Mapped[EnvironmentCategory] = mapped_column(
        enum_column(EnvironmentCategory, "environment_category"), index=True
    )
    name: Mapped[str] = mapped_column(String(200))
    description: Mapped[str] = mapped_column(Text, default="")
    spec: Mapped[dict[str, Any]] = mapped_column(JSONDoc)
    seed: Mapped[int | None]

    trajectories: Mapped[list[Trajectory]] = relationship(
        back_populates="environment", cascade="all, delete-orphan", passive_deletes=True
    )


class Trajectory(CreatedAt, Base):
    """A timestamped PR2 base path: ``waypoints`` is a list of ``[x, y, theta, t_s]``."""

    __tablename__ = "trajectories"
    __table_args__ = (
        CheckConstraint("duration_s > 0", name="duration_positive"),
        CheckConstraint("length_m >= 0", name="length_nonnegative"),
    )

    id: Mapped[str] = mapped_column(DATASET_ID, primary_key=True)
    environment_id: Mapped[str] = mapped_column(
        ForeignKey("environments.id", ondelete="CASCADE"), index=True
    )
    waypoints: Mapped[list[list[float]]] = mapped_column(JSONDoc)
    duration_s: Mapped[float]
    length_m: Mapped[float]
    speed_mps: Mapped[float]
    source: Mapped[str] = mapped_column(String(32), default="sampled")
    seed: Mapped[int | None]
    updated_at: Mapped[dt.datetime | None]

    environment: Mapped[Environment] = relationship(back_populates="trajectories")
