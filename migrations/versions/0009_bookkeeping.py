"""Bookkeeping (issue 28): a study row's tags, note and archive mark; a run's provenance.

``studies.tags_json`` (a JSON object: ``{"key": "value", "word": null}``), ``studies.note`` and
``studies.archived_at`` (NULL: shown in the default lists) are what a researcher writes with
``delibctl batches tag / note / archive``; ``runs.provenance_json`` is what a run records of
where it ran (the source's commit and whether it was dirty, the Python, pymunk, numpy and
SQLAlchemy versions, the host). All four are NULL on the rows stored before this revision:
not recorded, never guessed. None of them is among what ``db fingerprint`` digests.

Revision ID: 0009
Revises: 0008
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009"
down_revision: str | Sequence[str] | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # Nullable ADD COLUMNs, in place on SQLite too (no batch recreate: as in 0008, recreating
    # the studies table would unlink every run's foreign key).
    op.add_column("studies", sa.Column("tags_json", sa.Text(), nullable=True))
    op.add_column("studies", sa.Column("note", sa.Text(), nullable=True))
    op.add_column("studies", sa.Column("archived_at", sa.DateTime(), nullable=True))
    op.add_column("runs", sa.Column("provenance_json", sa.Text(), nullable=True))


def downgrade() -> None:
    # delibctl never downgrades a database: restore the backup `delibctl db upgrade` made.
    raise NotImplementedError("delibctl does not support schema downgrades")
