"""Samples record the percept's raw features (issue 29): what a learnt coordinator learns its
problem classes from, and what `aslib export` gives as ASlib features.

``samples.features_json``: the measurements behind the class's bins (distance in m, speed in
m/s, the impending collisions as 0/1, the direction's cosine, the arrival time in s), a JSON
list in the run's ``perception.features`` order. NULL on samples stored before this revision:
not recorded, never guessed. Not among what ``db fingerprint`` digests.

Revision ID: 0010
Revises: 0009
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0010"
down_revision: str | Sequence[str] | None = "0009"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # A nullable ADD COLUMN, in place on SQLite too (no batch recreate: ids and keys kept).
    op.add_column("samples", sa.Column("features_json", sa.Text(), nullable=True))


def downgrade() -> None:
    # delibctl never downgrades a database: restore the backup `delibctl db upgrade` made.
    raise NotImplementedError("delibctl does not support schema downgrades")
