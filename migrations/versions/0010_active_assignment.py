"""trajectory_loads.band and trajectory_informativeness: the active hand-out

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-23 15:00:00.000000

The learn job scores every trajectory with a video by what labelling it would
teach the new model (``trajectory_informativeness``, one row per model version
and trajectory) and copies each score's quantile band to ``trajectory_loads``.
Under ``PLANIT_CROWD_ASSIGNMENT=active`` the hand-out reads the load rows in
the order of ``ix_trajectory_loads_active`` (least ``load + band``, then
``rank``): one LIMIT-ed index scan, as for the balanced order (docs/crowd.md).

``band`` is added with ``ADD COLUMN … DEFAULT 0``, not by recreating the table:
0007's triggers write ``trajectory_loads`` with an explicit column list, so the
default fills it, and every existing row starts in band 0 (balanced order).
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0010"
down_revision: str | None = "0009"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.add_column(
        "trajectory_loads",
        sa.Column("band", sa.Integer(), server_default="0", nullable=False),
    )
    op.create_index(
        "ix_trajectory_loads_active",
        "trajectory_loads",
        ["has_video", "is_gold", sa.text("(load + band)"), "rank"],
        unique=False,
    )
    op.create_table(
        "trajectory_informativeness",
        sa.Column("model_version_id", sa.Integer(), nullable=False),
        sa.Column("trajectory_id", sa.String(length=64), nullable=False),
        sa.Column("score", sa.Double(), nullable=False),
        sa.Column("band", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(
            ["model_version_id"],
            ["model_versions.id"],
            name=op.f("fk_trajectory_informativeness_model_version_id_model_versions"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["trajectory_id"],
            ["trajectories.id"],
            name=op.f("fk_trajectory_informativeness_trajectory_id_trajectories"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint(
            "model_version_id", "trajectory_id", name=op.f("pk_trajectory_informativeness")
        ),
    )


def downgrade() -> None:
    op.drop_table("trajectory_informativeness")
    op.drop_index("ix_trajectory_loads_active", table_name="trajectory_loads")
    # A plain DROP COLUMN (SQLite 3.35+), not batch mode: recreating trajectory_loads
    # would leave 0007's triggers pointing at a dropped table.
    op.drop_column("trajectory_loads", "band")
