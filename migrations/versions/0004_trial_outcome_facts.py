"""What a trial's outcome rests on: the goalie touched the ball, the ball was goal-bound, the
ball was within reach (issue 10's outcome measures and reachability ceiling).

Nullable: a trial stored before this revision did not record them, and the analysis says
"not recorded" for it rather than guessing (False would claim a fact nobody measured).

Revision ID: 0004
Revises: 0003
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | Sequence[str] | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # Batch mode as in 0002: nullable ADD COLUMNs are done in place ("auto"), so existing
    # trials keep their ids and get NULLs.
    with op.batch_alter_table("trials") as batch:
        batch.add_column(sa.Column("touched", sa.Boolean(), nullable=True))
        batch.add_column(sa.Column("goal_bound", sa.Boolean(), nullable=True))
        batch.add_column(sa.Column("reachable", sa.Boolean(), nullable=True))


def downgrade() -> None:
    # delibctl never downgrades a database: restore the backup `delibctl db upgrade` made.
    raise NotImplementedError("delibctl does not support schema downgrades")
