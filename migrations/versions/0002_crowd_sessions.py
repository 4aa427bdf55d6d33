"""crowd session tokens, task positions, gold agreement

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13 10:58:56.822329
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("assignments", schema=None) as batch_op:
        # Assignments made before this revision become their session's first task.
        batch_op.add_column(sa.Column("position", sa.Integer(), nullable=False, server_default="0"))
    with op.batch_alter_table("assignments", schema=None) as batch_op:
        batch_op.alter_column("position", server_default=None)

    with op.batch_alter_table("label_submissions", schema=None) as batch_op:
        batch_op.add_column(sa.Column("gold_agreement", sa.Double(), nullable=True))

    with op.batch_alter_table("labeling_sessions", schema=None) as batch_op:
        batch_op.add_column(sa.Column("token_hash", sa.String(length=64), nullable=True))
        batch_op.create_index(
            batch_op.f("ix_labeling_sessions_token_hash"), ["token_hash"], unique=True
        )


def downgrade() -> None:
    with op.batch_alter_table("labeling_sessions", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_labeling_sessions_token_hash"))
        batch_op.drop_column("token_hash")

    with op.batch_alter_table("label_submissions", schema=None) as batch_op:
        batch_op.drop_column("gold_agreement")

    with op.batch_alter_table("assignments", schema=None) as batch_op:
        batch_op.drop_column("position")
