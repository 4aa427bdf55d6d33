"""environments.category: the manipulation scenes' category

Revision ID: 0009
Revises: 0007
Create Date: 2026-12-15 14:40:00.000000

A manipulation scene is an environment with category ``manipulation`` (its
``spec`` a ``planit.manipulation.spec.ManipulationScene``), so trajectories,
assignments, labels and videos work for it unchanged (docs/manipulation.md).
The category is a VARCHAR with a named CHECK, not a native enum: the column
grows to VARCHAR(12) and the CHECK admits the new value.

On SQLite the table is *not* recreated (``batch_alter_table``): with foreign
keys on, dropping ``environments`` deletes every trajectory by cascade. The
CHECK and the declared length are changed in the stored schema instead, the
procedure SQLite documents for loosening a constraint ("Making Other Kinds Of
Table Schema Changes", https://www.sqlite.org/lang_altertable.html): rows
stay as they are, since every old value satisfies the new CHECK, and SQLite
does not enforce VARCHAR lengths.
"""

from collections.abc import Sequence

from alembic import op

revision: str = "0009"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

CHECK = "ck_environments_environment_category"
OLD_DDL = ("category VARCHAR(11) NOT NULL", "CHECK (category IN ('bedroom', 'living_room'))")
NEW_DDL = (
    "category VARCHAR(12) NOT NULL",
    "CHECK (category IN ('bedroom', 'living_room', 'manipulation'))",
)


def _sqlite_rewrite(old: tuple[str, str], new: tuple[str, str]) -> None:
    conn = op.get_bind()
    sql = conn.exec_driver_sql(
        "SELECT sql FROM sqlite_master WHERE type = 'table' AND name = 'environments'"
    ).scalar_one()
    for before, after in zip(old, new, strict=True):
        if before not in sql:
            raise RuntimeError(f"environments: expected {before!r} in its stored schema")
        sql = sql.replace(before, after)
    version = conn.exec_driver_sql("PRAGMA schema_version").scalar_one()
    conn.exec_driver_sql("PRAGMA writable_schema = ON")
    try:
        conn.exec_driver_sql(
            "UPDATE sqlite_master SET sql = ? WHERE type = 'table' AND name = 'environments'",
            (sql,),
        )
        conn.exec_driver_sql(f"PRAGMA schema_version = {int(version) + 1}")
    finally:
        conn.exec_driver_sql("PRAGMA writable_schema = OFF")
    problems = conn.exec_driver_sql("PRAGMA integrity_check").scalars().all()
    if problems != ["ok"]:
        raise RuntimeError(f"integrity_check after the schema change: {problems}")


def upgrade() -> None:
    if op.get_bind().dialect.name == "sqlite":
        _sqlite_rewrite(OLD_DDL, NEW_DDL)
        return
    op.execute("ALTER TABLE environments ALTER COLUMN category TYPE VARCHAR(12)")
    op.execute(f"ALTER TABLE environments DROP CONSTRAINT {CHECK}")
    op.execute(
        f"ALTER TABLE environments ADD CONSTRAINT {CHECK} "
        "CHECK (category IN ('bedroom', 'living_room', 'manipulation'))"
    )


def downgrade() -> None:
    # Manipulation scenes cannot live under the old CHECK: they go, with their
    # trajectories, labels and videos (ON DELETE CASCADE).
    op.execute("DELETE FROM environments WHERE category = 'manipulation'")
    if op.get_bind().dialect.name == "sqlite":
        _sqlite_rewrite(NEW_DDL, OLD_DDL)
        return
    op.execute(f"ALTER TABLE environments DROP CONSTRAINT {CHECK}")
    op.execute(
        f"ALTER TABLE environments ADD CONSTRAINT {CHECK} "
        "CHECK (category IN ('bedroom', 'living_room'))"
    )
    op.execute("ALTER TABLE environments ALTER COLUMN category TYPE VARCHAR(11)")
