"""Samples record their propensity: the probability the selector chose the acting arm
(issue 14: off-policy evaluation weighs logged samples by it).

NULL on samples stored before this revision (not recorded, never guessed: the estimators refuse
a log without it) and on arms scored without acting.

Revision ID: 0006
Revises: 0005
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | Sequence[str] | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("samples") as batch:  # a nullable ADD COLUMN: in place, ids kept
        batch.add_column(sa.Column("propensity", sa.Double(), nullable=True))


def downgrade() -> None:
    # delibctl never downgrades a database: restore the backup `delibctl db upgrade` made.
    raise NotImplementedError("delibctl does not support schema downgrades")
