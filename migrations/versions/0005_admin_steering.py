"""what the admin dashboard steers: bans, gold authors, job progress, what a version used

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-15 11:00:00.000000
"""

from collections.abc import Sequence
from typing import Any

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _json() -> sa.types.TypeEngine[Any]:
    return sa.JSON().with_variant(postgresql.JSONB(astext_type=sa.Text()), "postgresql")


def upgrade() -> None:
    with op.batch_alter_table("annotators") as batch:
        batch.add_column(sa.Column("banned_at", sa.DateTime(timezone=True), nullable=True))
        batch.add_column(sa.Column("banned_by", sa.String(length=100), nullable=True))
    with op.batch_alter_table("gold_segments") as batch:
        batch.add_column(sa.Column("created_by", sa.String(length=100), nullable=True))
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("progress_done", sa.Integer(), nullable=True))
        batch.add_column(sa.Column("progress_total", sa.Integer(), nullable=True))
    with op.batch_alter_table("model_versions") as batch:
        batch.add_column(sa.Column("learn_settings", _json(), nullable=True))
        batch.add_column(sa.Column("evaluation", _json(), nullable=True))
        batch.add_column(sa.Column("evaluated_at", sa.DateTime(timezone=True), nullable=True))
    op.create_table(
        "model_version_annotators",
        sa.Column("model_version_id", sa.Integer(), nullable=False),
        sa.Column("annotator_id", sa.Integer(), nullable=False),
        sa.Column("n_labels", sa.Integer(), nullable=False),
        sa.Column("weight", sa.Double(), nullable=False),
        sa.ForeignKeyConstraint(
            ["annotator_id"],
            ["annotators.id"],
            name=op.f("fk_model_version_annotators_annotator_id_annotators"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["model_version_id"],
            ["model_versions.id"],
            name=op.f("fk_model_version_annotators_model_version_id_model_versions"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint(
            "model_version_id", "annotator_id", name=op.f("pk_model_version_annotators")
        ),
    )
    op.create_index(
        op.f("ix_model_version_annotators_annotator_id"),
        "model_version_annotators",
        ["annotator_id"],
        unique=False,
    )


def downgrade() -> None:
    op.drop_index(
        op.f("ix_model_version_annotators_annotator_id"), table_name="model_version_annotators"
    )
    op.drop_table("model_version_annotators")
    with op.batch_alter_table("model_versions") as batch:
        batch.drop_column("evaluated_at")
        batch.drop_column("evaluation")
        batch.drop_column("learn_settings")
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("progress_total")
        batch.drop_column("progress_done")
    with op.batch_alter_table("gold_segments") as batch:
        batch.drop_column("created_by")
    with op.batch_alter_table("annotators") as batch:
        batch.drop_column("banned_by")
        batch.drop_column("banned_at")
