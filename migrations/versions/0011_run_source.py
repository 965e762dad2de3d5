"""A run may read its trials from another run: ``runs.source_run_id`` (issue 30).

A robustness variant's run that its change cannot reach is the base study's same run
(experiments/reuse.py). Until this revision its trials and samples were copied under the
variant's run; from here on such a run holds no trial rows of its own and names the run whose
rows it reads (a completed run that itself reads its own: one hop). NULL: the run's trials are
its own, as every run stored before this revision. Every reader goes through
``store/reuse.py`` (``ROWS_OF``), so ``db fingerprint`` of a variant is what it was with copies.
No ON DELETE: a source is not deleted under its readers; ``studies delete`` first copies its
rows into each run that reads them (store/reuse.py ``materialise``).

Revision ID: 0011
Revises: 0010
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0011"
down_revision: str | Sequence[str] | None = "0010"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # ADD COLUMN in place, as 0008 did for studies.parent_id: a batch recreate of the runs table
    # would drop it under the trials' and snapshots' foreign keys. SQLite takes the reference inline.
    if op.get_bind().dialect.name == "sqlite":
        op.execute("ALTER TABLE runs ADD COLUMN source_run_id INTEGER "
                   "CONSTRAINT fk_runs_source_run_id REFERENCES runs (id)")
    else:
        op.add_column("runs", sa.Column("source_run_id", sa.Integer(), nullable=True))
        op.create_foreign_key("fk_runs_source_run_id", "runs", "runs", ["source_run_id"], ["id"])
    op.create_index("ix_runs_source_run_id", "runs", ["source_run_id"])


def downgrade() -> None:
    # delibctl never downgrades a database: restore the backup `delibctl db upgrade` made.
    raise NotImplementedError("delibctl does not support schema downgrades")
