"""counters of labels and chunks per (campaign, iteration); labels.trajectory_id; keyset indexes

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-14 10:00:00

Status routes read ``campaign_counters`` instead of counting a campaign's labels and chunks per
request; label pages are index ranges (campaign, [filter,] id). Existing rows are backfilled: the
counters from COUNT(*) over labels and chunks, ``labels.trajectory_id`` from the label's state.
Run it with the workers stopped: the backfill and the index builds lock ``labels`` for writes
while they run.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

BACKFILL_COUNTERS = """
INSERT INTO campaign_counters (campaign_id, iteration, labels, safe_labels,
                               chunks_queued, chunks_started, chunks_finished, chunks_failed)
SELECT campaign_id, iteration, SUM(labels), SUM(safe_labels),
       SUM(chunks_queued), SUM(chunks_started), SUM(chunks_finished), SUM(chunks_failed)
FROM (
    SELECT campaign_id, iteration, COUNT(*) AS labels, SUM(CASE WHEN safe THEN 1 ELSE 0 END) AS safe_labels,
           0 AS chunks_queued, 0 AS chunks_started, 0 AS chunks_finished, 0 AS chunks_failed
    FROM labels GROUP BY campaign_id, iteration
    UNION ALL
    SELECT campaign_id, iteration, 0, 0,
           SUM(CASE WHEN status = 'queued' THEN 1 ELSE 0 END),
           SUM(CASE WHEN status = 'started' THEN 1 ELSE 0 END),
           SUM(CASE WHEN status = 'finished' THEN 1 ELSE 0 END),
           SUM(CASE WHEN status = 'failed' THEN 1 ELSE 0 END)
    FROM chunks GROUP BY campaign_id, iteration
) AS per_table
GROUP BY campaign_id, iteration
"""

BACKFILL_TRAJECTORY = """
UPDATE labels SET trajectory_id = (
    SELECT trigger_states.trajectory_id FROM trigger_states WHERE trigger_states.id = labels.state_id
)
"""

PAGE_INDEXES = {
    "ix_labels_campaign_page": ["campaign_id", "id"],
    "ix_labels_campaign_safe": ["campaign_id", "safe", "id"],
    "ix_labels_campaign_reason": ["campaign_id", "reason", "id"],
    "ix_labels_campaign_trajectory": ["campaign_id", "trajectory_id", "id"],
}


def upgrade() -> None:
    op.create_table(
        "campaign_counters",
        sa.Column("campaign_id", sa.Integer(), nullable=False),
        sa.Column("iteration", sa.Integer(), nullable=False),
        sa.Column("labels", sa.BigInteger(), server_default="0", nullable=False),
        sa.Column("safe_labels", sa.BigInteger(), server_default="0", nullable=False),
        sa.Column("chunks_queued", sa.Integer(), server_default="0", nullable=False),
        sa.Column("chunks_started", sa.Integer(), server_default="0", nullable=False),
        sa.Column("chunks_finished", sa.Integer(), server_default="0", nullable=False),
        sa.Column("chunks_failed", sa.Integer(), server_default="0", nullable=False),
        sa.ForeignKeyConstraint(
            ["campaign_id"], ["campaigns.id"], name=op.f("fk_campaign_counters_campaign_id_campaigns")
        ),
        sa.PrimaryKeyConstraint("campaign_id", "iteration", name=op.f("pk_campaign_counters")),
    )
    op.execute(BACKFILL_COUNTERS)

    # nullable first, filled from the states, then NOT NULL (SQLite: one copy-and-swap of the table)
    with op.batch_alter_table("labels", schema=None) as batch_op:
        batch_op.add_column(sa.Column("trajectory_id", sa.Integer(), nullable=True))
    op.execute(BACKFILL_TRAJECTORY)
    with op.batch_alter_table("labels", schema=None) as batch_op:
        batch_op.alter_column("trajectory_id", existing_type=sa.Integer(), nullable=False)
        batch_op.create_foreign_key(
            batch_op.f("fk_labels_trajectory_id_trajectories"), "trajectories", ["trajectory_id"], ["id"]
        )
        # the iteration index gains id, so an iteration's page is one ordered range too
        batch_op.drop_index("ix_labels_campaign_iteration")
        batch_op.create_index(
            "ix_labels_campaign_iteration", ["campaign_id", "iteration", "id"], unique=False
        )
        for name, columns in PAGE_INDEXES.items():
            batch_op.create_index(name, columns, unique=False)


def downgrade() -> None:
    with op.batch_alter_table("labels", schema=None) as batch_op:
        for name in PAGE_INDEXES:
            batch_op.drop_index(name)
        batch_op.drop_index("ix_labels_campaign_iteration")
        batch_op.create_index("ix_labels_campaign_iteration", ["campaign_id", "iteration"], unique=False)
        batch_op.drop_constraint(batch_op.f("fk_labels_trajectory_id_trajectories"), type_="foreignkey")
        batch_op.drop_column("trajectory_id")
    op.drop_table("campaign_counters")
