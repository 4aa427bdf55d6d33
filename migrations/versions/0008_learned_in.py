"""label_submissions.learned_in: the relearn watermark that does not depend on id order

Revision ID: 0008
Revises: 0006
Create Date: 2026-12-15 12:00:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("label_submissions") as batch:
        batch.add_column(sa.Column("learned_in", sa.Integer(), nullable=True))
        batch.create_foreign_key(
            op.f("fk_label_submissions_learned_in_model_versions"),
            "model_versions",
            ["learned_in"],
            ["id"],
            ondelete="SET NULL",
        )
        batch.create_index(op.f("ix_label_submissions_learned_in"), ["learned_in"], unique=False)
    # What the old id watermark said: a submission was learned by the first published
    # version whose last_submission_id reached it.
    op.execute(
        "UPDATE label_submissions SET learned_in = ("
        "SELECT min(v.id) FROM model_versions v "
        "WHERE v.published_at IS NOT NULL AND v.last_submission_id >= label_submissions.id)"
    )


def downgrade() -> None:
    with op.batch_alter_table("label_submissions") as batch:
        batch.drop_index(op.f("ix_label_submissions_learned_in"))
        batch.drop_constraint(
            op.f("fk_label_submissions_learned_in_model_versions"), type_="foreignkey"
        )
        batch.drop_column("learned_in")
