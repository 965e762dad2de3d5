"""An index on the runs' study, so study queries start from the study's runs.

Every report and summary query joins samples -> trials -> runs -> studies and filters on the
study's name. Without an index on ``runs.study_id`` SQLite's planner walks all samples (in the
order of the arm index, for the GROUP BY) and looks each one's run up: time grows with every
sample in the store, ~0.5 s per 300,000 samples. With it, it goes study -> its runs -> their
trials -> their samples, and only the study's own rows are read (benchmarks/run.py, "scale").

Revision ID: 0003
Revises: 0002
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = "0003"
down_revision: str | Sequence[str] | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("runs") as batch:
        batch.create_index("ix_runs_study_id", ["study_id"])


def downgrade() -> None:
    # delibctl never downgrades a database: restore the backup `delibctl db upgrade` made.
    raise NotImplementedError("delibctl does not support schema downgrades")
