"""Initial schema: studies, runs, trials, samples, profile sets, snapshots, knowledge.

Revision ID: 0001
Revises:
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0001"
down_revision: str | Sequence[str] | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# Spelled out rather than imported from delibctl.store.models: a revision must keep building
# the schema it built on the day it was written, whatever the models say later.
STATUS_CHECK = "status IN ('running', 'completed', 'interrupted', 'failed')"
# op.f(): the names are final, whatever naming convention the models' metadata uses.


def upgrade() -> None:
    op.create_table(
        "studies",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("config_json", sa.Text(), nullable=False),
        sa.Column("seed", sa.BigInteger(), nullable=False),
        sa.Column("status", sa.String(20), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.Column("updated_at", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_studies"),
        sa.UniqueConstraint("name", name="uq_studies_name"),
        sa.CheckConstraint(STATUS_CHECK, name=op.f("ck_studies_status")),
    )
    op.create_table(
        "runs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("study_id", sa.Integer(), nullable=True),
        sa.Column("kind", sa.String(40), nullable=False),
        sa.Column("selector", sa.String(40), nullable=False),
        sa.Column("process", sa.String(40), nullable=True),
        sa.Column("profile_set", sa.String(200), nullable=True),
        sa.Column("learn", sa.Boolean(), nullable=False),
        sa.Column("config_json", sa.Text(), nullable=False),
        sa.Column("seed", sa.BigInteger(), nullable=False),
        sa.Column("run_index", sa.Integer(), nullable=False),
        sa.Column("trials_planned", sa.Integer(), nullable=False),
        sa.Column("package_version", sa.String(40), nullable=False),
        sa.Column("status", sa.String(20), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.Column("updated_at", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_runs"),
        sa.UniqueConstraint("name", name="uq_runs_name"),
        sa.ForeignKeyConstraint(
            ["study_id"], ["studies.id"], name="fk_runs_study_id_studies", ondelete="SET NULL"
        ),
        sa.CheckConstraint(STATUS_CHECK, name=op.f("ck_runs_status")),
    )
    op.create_table(
        "trials",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("trial_index", sa.Integer(), nullable=False),
        sa.Column("seed", sa.BigInteger(), nullable=False),
        sa.Column("outcome", sa.String(20), nullable=False),
        sa.Column("duration_s", sa.Double(), nullable=False),
        sa.Column("steps", sa.Integer(), nullable=False),
        sa.Column("extra_steps", sa.Integer(), nullable=False),
        sa.Column("modelled_ms", sa.Double(), nullable=False),
        sa.Column("cycles", sa.Integer(), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_trials"),
        sa.UniqueConstraint("run_id", "trial_index", name="uq_trials_run_id_trial_index"),
        sa.ForeignKeyConstraint(["run_id"], ["runs.id"], name="fk_trials_run_id_runs", ondelete="CASCADE"),
    )
    op.create_table(
        "samples",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("trial_id", sa.Integer(), nullable=False),
        sa.Column("cycle", sa.Integer(), nullable=False),
        sa.Column("problem_class", sa.Integer(), nullable=False),
        sa.Column("process", sa.String(40), nullable=False),
        sa.Column("budget_ms", sa.Double(), nullable=False),
        sa.Column("error", sa.Double(), nullable=False),
        sa.Column("reward", sa.Double(), nullable=False),
        sa.Column("modelled_ms", sa.Double(), nullable=False),
        sa.Column("wall_ms", sa.Double(), nullable=False),
        sa.Column("exploration", sa.Boolean(), nullable=False),
        sa.Column("acted", sa.Boolean(), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_samples"),
        sa.ForeignKeyConstraint(
            ["trial_id"], ["trials.id"], name="fk_samples_trial_id_trials", ondelete="CASCADE"
        ),
    )
    op.create_index("ix_samples_trial_id", "samples", ["trial_id"])
    op.create_table(
        "profile_sets",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.Column("updated_at", sa.DateTime(), nullable=False),
        sa.Column("alpha", sa.Double(), nullable=True),
        sa.PrimaryKeyConstraint("id", name="pk_profile_sets"),
        sa.UniqueConstraint("name", name="uq_profile_sets_name"),
    )
    op.create_table(
        "profiles",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("set_id", sa.Integer(), nullable=False),
        sa.Column("problem_class", sa.Integer(), nullable=False),
        sa.Column("process", sa.String(40), nullable=False),
        sa.Column("budget_ms", sa.Double(), nullable=False),
        sa.Column("q", sa.Double(), nullable=False),
        sa.Column("count", sa.Integer(), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_profiles"),
        sa.UniqueConstraint(
            "set_id",
            "problem_class",
            "process",
            "budget_ms",
            name="uq_profiles_set_id_problem_class_process_budget_ms",
        ),
        sa.ForeignKeyConstraint(
            ["set_id"], ["profile_sets.id"], name="fk_profiles_set_id_profile_sets", ondelete="CASCADE"
        ),
    )
    op.create_table(
        "profile_snapshots",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("set_id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=True),
        sa.Column("label", sa.String(200), nullable=False),
        sa.Column("trials_done", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_profile_snapshots"),
        sa.ForeignKeyConstraint(
            ["set_id"],
            ["profile_sets.id"],
            name="fk_profile_snapshots_set_id_profile_sets",
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["run_id"], ["runs.id"], name="fk_profile_snapshots_run_id_runs", ondelete="SET NULL"
        ),
    )
    op.create_table(
        "snapshot_entries",
        sa.Column("snapshot_id", sa.Integer(), nullable=False),
        sa.Column("problem_class", sa.Integer(), nullable=False),
        sa.Column("process", sa.String(40), nullable=False),
        sa.Column("budget_ms", sa.Double(), nullable=False),
        sa.Column("q", sa.Double(), nullable=False),
        sa.Column("count", sa.Integer(), nullable=False),
        sa.PrimaryKeyConstraint(
            "snapshot_id", "problem_class", "process", "budget_ms", name="pk_snapshot_entries"
        ),
        sa.ForeignKeyConstraint(
            ["snapshot_id"],
            ["profile_snapshots.id"],
            name="fk_snapshot_entries_snapshot_id_profile_snapshots",
            ondelete="CASCADE",
        ),
    )
    op.create_table(
        "knowledge",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("seed", sa.BigInteger(), nullable=False),
        sa.Column("digest", sa.String(64), nullable=False),
        sa.Column("json", sa.Text(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_knowledge"),
        sa.UniqueConstraint("digest", name="uq_knowledge_digest"),
    )
    op.create_index("ix_knowledge_seed", "knowledge", ["seed"])


def downgrade() -> None:
    # delibctl never downgrades a database: restore the backup `delibctl db upgrade` made.
    raise NotImplementedError("delibctl does not support schema downgrades")
