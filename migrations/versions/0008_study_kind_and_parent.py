"""Every study row says what it is and what it belongs to: ``kind`` and ``parent_id`` (issue 27).

Until this revision a row's kind and parent were read from its name (``S:exp1``, ``S-r1``,
``S~time_model=used``, ``S@alpha=0.1``) and from its config's format. From here on they are
columns, written when the row is made, and code never parses a name for meaning. A reproduce
study gets a row of its own (kind ``study``) that its batches name as their parent; before, a
study existed only as the prefix of its batches' names.

This upgrade is the one place where today's names are read for meaning, once, to fill the
columns of an existing store: each rule below is the convention the code that wrote those rows
followed. The conventions are copied here rather than imported, so that a later change of the
code cannot change what this revision does. Nothing that ``db fingerprint`` digests changes
(studies are not among its tables).

Revision ID: 0008
Revises: 0007
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | Sequence[str] | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# The config formats of the rows the code wrote before this revision, and the kind each is (a
# batch's kind is its config's: train, validate or evaluate).
BATCH_FORMAT = "delibctl-batch/1"
KIND_OF_FORMAT = {
    "delibctl-replicates/1": "group",
    "delibctl-sweep/1": "sweep",
    "delibctl-sensitivity/1": "sensitivity",
}
STUDY_FORMAT = "delibctl-study/1"
# The robustness variants' name suffixes (experiments/robustness.py, as of revision 0007).
VARIANT_KEYS = ("time_model=used", "measure=cycle", "tolerance*0.5", "tolerance*2", "lookahead*0.5", "lookahead*2")


def upgrade() -> None:
    # No ON DELETE: a row with parts cannot be deleted before them (nor could SQLite's inline
    # reference below carry one that its reflection reads back). ADD COLUMNs in place: a batch recreate of the studies table (SQLite's way to add a
    # constraint) would drop the old table under the runs' foreign key (delibctl's SQLite runs
    # with foreign keys on) and unlink every run. SQLite takes the reference inline instead.
    op.add_column("studies", sa.Column("kind", sa.String(40), nullable=True))
    if op.get_bind().dialect.name == "sqlite":
        op.execute("ALTER TABLE studies ADD COLUMN parent_id INTEGER "
                   "CONSTRAINT fk_studies_parent_id REFERENCES studies (id)")
    else:
        op.add_column("studies", sa.Column("parent_id", sa.Integer(), nullable=True))
        op.create_foreign_key("fk_studies_parent_id", "studies", "studies", ["parent_id"], ["id"])
    op.create_index("ix_studies_parent_id", "studies", ["parent_id"])
    conn = op.get_bind()
    rows = _rows(conn)
    for name, row in rows.items():
        fmt = row["config"].get("format")
        kind = str(row["config"].get("kind", "evaluate")) if fmt == BATCH_FORMAT else KIND_OF_FORMAT.get(fmt, "unknown")
        conn.execute(sa.text("UPDATE studies SET kind = :kind WHERE id = :id"), {"kind": kind, "id": row["id"]})
    # A reproduce study's own row, made from its training batch (the batch every study has).
    for name, row in list(rows.items()):
        head = name[: -len(":exp1")] if name.endswith(":exp1") else None
        if head and head not in rows and row["config"].get("format") == BATCH_FORMAT:
            parts = [r for n, r in rows.items() if n.startswith(head + ":")]
            status = "completed" if all(r["status"] == "completed" for r in parts) else "running"
            config = {"format": STUDY_FORMAT, "config": row["config"].get("config", {})}
            conn.execute(
                sa.text("INSERT INTO studies (name, config_json, seed, status, created_at, updated_at, kind) "
                        "VALUES (:name, :config, :seed, :status, :created, :updated, 'study')"),
                {"name": head, "config": json.dumps(config), "seed": row["seed"], "status": status,
                 "created": row["created_at"], "updated": row["updated_at"]})
    rows = _rows(conn)
    parents: dict[str, str] = {}
    for name, row in rows.items():
        head, sep, _ = name.partition(":")
        if sep and head in rows and rows[head]["kind"] == "study":
            parents[name] = head  # a study's batch
        cfg = row["config"]
        for member in cfg.get("members", ()) if row["kind"] == "group" else ():
            parents[member["study"]] = name
        for point in cfg.get("points", ()) if row["kind"] == "sweep" else ():
            parents[point["study"]] = name
        for level in cfg.get("levels", ()) if row["kind"] == "sensitivity" else ():
            parents[level["batch"]] = name
    for name, row in rows.items():
        base, sep, key = name.rpartition("~")
        if sep and key in VARIANT_KEYS and base in rows and name not in parents and row["kind"] in ("study", "group"):
            parents[name] = base  # a robustness variant of a study or group, which says which
            conn.execute(sa.text("UPDATE studies SET config_json = :config WHERE id = :id"),
                         {"config": json.dumps({**row["config"], "variant": key}), "id": row["id"]})
    for child, parent in parents.items():
        if child in rows and parent in rows:
            conn.execute(sa.text("UPDATE studies SET parent_id = :parent WHERE id = :id"),
                         {"parent": rows[parent]["id"], "id": rows[child]["id"]})


def _rows(conn: Any) -> dict[str, dict[str, Any]]:
    out = {}
    for id_, name, config_json, seed, status, created, updated, kind in conn.execute(sa.text(
            "SELECT id, name, config_json, seed, status, created_at, updated_at, kind FROM studies ORDER BY id")):
        try:
            config = json.loads(config_json)
        except ValueError:
            config = {}
        out[name] = {"id": id_, "config": config if isinstance(config, dict) else {}, "seed": seed, "status": status,
                     "created_at": created, "updated_at": updated, "kind": kind}
    return out


def downgrade() -> None:
    # delibctl never downgrades a database: restore the backup `delibctl db upgrade` made.
    raise NotImplementedError("delibctl does not support schema downgrades")
