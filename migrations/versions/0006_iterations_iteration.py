"""iterations.k is iterations.iteration, as the column is named on every other table

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-16 20:00:00

A rename of the column and of its unique constraint (campaign_id, iteration); the rows stay as they
are. batch_alter_table: SQLite recreates the table, PostgreSQL alters it in place. Run it with the
API, trainer and workers stopped: code of either side names only its own column.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _rename(old: str, new: str) -> None:
    with op.batch_alter_table("iterations", schema=None) as batch_op:
        batch_op.drop_constraint(f"uq_iterations_campaign_id_{old}", type_="unique")
        batch_op.alter_column(old, new_column_name=new, existing_type=sa.Integer(), existing_nullable=False)
    # a batch of its own: in the batch that renames the column, SQLite's copy of the table would
    # silently leave out a constraint on the new name
    with op.batch_alter_table("iterations", schema=None) as batch_op:
        batch_op.create_unique_constraint(f"uq_iterations_campaign_id_{new}", ["campaign_id", new])


def upgrade() -> None:
    _rename("k", "iteration")


def downgrade() -> None:
    _rename("iteration", "k")
