"""An index on the trials' (run, outcome), so listing runs reads no trial rows.

`runs list` shows every run with its trials done and interceptions: a count and a sum of
``outcome = 'intercepted'`` over all trials, grouped by run. Through the (run_id, trial_index)
index SQLite still looked each trial's row up for its outcome: 0.22 s at 10^7 samples (500,000
trials), growing with every trial stored. With (run_id, outcome) the index alone answers it:
0.06 s (issue 15, benchmarks/run.py "scale").

Revision ID: 0007
Revises: 0006
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = "0007"
down_revision: str | Sequence[str] | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("trials") as batch:
        batch.create_index("ix_trials_run_id_outcome", ["run_id", "outcome"])


def downgrade() -> None:
    # delibctl never downgrades a database: restore the backup `delibctl db upgrade` made.
    raise NotImplementedError("delibctl does not support schema downgrades")
