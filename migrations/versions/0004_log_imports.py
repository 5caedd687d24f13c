"""log uploads: a file once (its bytes in parts), one log_imports row per trajectory made from it

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-16 15:00:00

The identity of a log upload is the file's content plus the import options (scenario, rate, scene):
the same file imported with another rate is another trajectory, and each trajectory links to its
file through ``log_imports`` (0002 linked a file to one trajectory only, so a second import of the
same file had no file). The bytes move to ``log_file_parts`` so that they are written and read a
piece at a time. Existing rows are carried over: each file's trajectory becomes its first import,
its bytes its single part. Downgrade keeps the first import of each file (0002 holds no more).
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _new_tables() -> None:
    op.create_table(
        "log_file_parts",
        sa.Column("log_file_id", sa.Integer(), nullable=False),
        sa.Column("part", sa.Integer(), nullable=False),
        sa.Column("data", sa.LargeBinary(), nullable=False),
        sa.ForeignKeyConstraint(
            ["log_file_id"], ["log_files.id"], name=op.f("fk_log_file_parts_log_file_id_log_files")
        ),
        sa.PrimaryKeyConstraint("log_file_id", "part", name=op.f("pk_log_file_parts")),
    )
    op.create_table(
        "log_imports",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("log_file_id", sa.Integer(), nullable=False),
        sa.Column("trajectory_id", sa.Integer(), nullable=False),
        sa.Column("options", sa.JSON(), nullable=False),
        sa.Column("summary", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["log_file_id"], ["log_files.id"], name=op.f("fk_log_imports_log_file_id_log_files")
        ),
        sa.ForeignKeyConstraint(
            ["trajectory_id"], ["trajectories.id"], name=op.f("fk_log_imports_trajectory_id_trajectories")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_log_imports")),
        sa.UniqueConstraint("trajectory_id", name=op.f("uq_log_imports_trajectory_id")),
    )
    with op.batch_alter_table("log_imports", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_log_imports_log_file_id"), ["log_file_id"], unique=False)


# SQLite alters a table by copying it and dropping the original, which a table that others
# reference cannot be: log_files is altered while nothing references it, its rows parked in
# scratch tables meanwhile (both ways)


def upgrade() -> None:
    op.execute(
        "CREATE TABLE scratch_log_rows AS SELECT id, trajectory_id, summary, data, created_at FROM log_files"
    )
    with op.batch_alter_table("log_files", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_log_files_trajectory_id"))
        batch_op.drop_constraint(batch_op.f("fk_log_files_trajectory_id_trajectories"), type_="foreignkey")
        batch_op.drop_column("trajectory_id")
        batch_op.drop_column("summary")
        batch_op.drop_column("data")
    _new_tables()
    op.execute(
        "INSERT INTO log_imports (log_file_id, trajectory_id, options, summary, created_at) "
        "SELECT id, trajectory_id, '{}', summary, created_at FROM scratch_log_rows"
    )
    op.execute(
        "INSERT INTO log_file_parts (log_file_id, part, data) SELECT id, 0, data FROM scratch_log_rows"
    )
    op.drop_table("scratch_log_rows")


def downgrade() -> None:
    conn = op.get_bind()
    scratch = op.create_table(
        "scratch_log_rows",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("trajectory_id", sa.Integer()),
        sa.Column("summary", sa.JSON()),
        sa.Column("data", sa.LargeBinary()),
    )
    parts = sa.table(
        "log_file_parts",
        sa.column("log_file_id", sa.Integer),
        sa.column("part", sa.Integer),
        sa.column("data", sa.LargeBinary),
    )
    imports = sa.table(
        "log_imports",
        sa.column("id", sa.Integer),
        sa.column("log_file_id", sa.Integer),
        sa.column("trajectory_id", sa.Integer),
        sa.column("summary", sa.JSON),
    )
    files = sa.table("log_files", sa.column("id", sa.Integer))
    for file_id in conn.execute(sa.select(files.c.id)).scalars().all():  # a file at a time
        first = conn.execute(
            sa.select(imports.c.trajectory_id, imports.c.summary)
            .where(imports.c.log_file_id == file_id)
            .order_by(imports.c.id)
            .limit(1)
        ).first()
        if first is None:
            continue  # a file without an import cannot exist in 0002
        chunks = conn.execute(
            sa.select(parts.c.data).where(parts.c.log_file_id == file_id).order_by(parts.c.part)
        ).scalars()
        conn.execute(
            sa.insert(scratch).values(
                id=file_id, trajectory_id=first[0], summary=first[1], data=b"".join(bytes(d) for d in chunks)
            )
        )
    with op.batch_alter_table("log_imports", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_log_imports_log_file_id"))
    op.drop_table("log_imports")
    op.drop_table("log_file_parts")
    op.execute("DELETE FROM log_files WHERE id NOT IN (SELECT id FROM scratch_log_rows)")
    with op.batch_alter_table("log_files", schema=None) as batch_op:
        batch_op.add_column(sa.Column("trajectory_id", sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column("summary", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("data", sa.LargeBinary(), nullable=True))
    for col in ("trajectory_id", "summary", "data"):
        op.execute(
            f"UPDATE log_files SET {col} = "
            f"(SELECT {col} FROM scratch_log_rows WHERE scratch_log_rows.id = log_files.id)"
        )
    op.drop_table("scratch_log_rows")
    with op.batch_alter_table("log_files", schema=None) as batch_op:
        batch_op.alter_column("trajectory_id", existing_type=sa.Integer(), nullable=False)
        batch_op.alter_column("summary", existing_type=sa.JSON(), nullable=False)
        batch_op.alter_column("data", existing_type=sa.LargeBinary(), nullable=False)
        batch_op.create_foreign_key(
            batch_op.f("fk_log_files_trajectory_id_trajectories"), "trajectories", ["trajectory_id"], ["id"]
        )
        batch_op.create_index(batch_op.f("ix_log_files_trajectory_id"), ["trajectory_id"], unique=False)
