"""the keyed hash of the client address a labeling session started from

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-15 12:00:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("labeling_sessions") as batch:
        batch.add_column(sa.Column("address_hash", sa.String(length=64), nullable=True))
    op.create_index(
        op.f("ix_labeling_sessions_address_hash"),
        "labeling_sessions",
        ["address_hash"],
        unique=False,
    )


def downgrade() -> None:
    op.drop_index(op.f("ix_labeling_sessions_address_hash"), table_name="labeling_sessions")
    with op.batch_alter_table("labeling_sessions") as batch:
        batch.drop_column("address_hash")
