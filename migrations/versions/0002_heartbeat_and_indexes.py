"""Run heartbeats (stale runs become 'interrupted') and an index on the samples' arm.

Revision ID: 0002
Revises: 0001
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | Sequence[str] | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # Batch mode so SQLite gets a table copy if it ever needs one; a nullable ADD COLUMN is
    # done in place ("auto"), so existing rows keep their ids and a NULL heartbeat.
    with op.batch_alter_table("runs") as batch:
        batch.add_column(sa.Column("heartbeat_at", sa.DateTime(), nullable=True))
    with op.batch_alter_table("samples") as batch:
        batch.create_index(
            "ix_samples_problem_class_process_budget_ms", ["problem_class", "process", "budget_ms"]
        )


def downgrade() -> None:
    # delibctl never downgrades a database: restore the backup `delibctl db upgrade` made.
    raise NotImplementedError("delibctl does not support schema downgrades")
