"""Profile sets record their provenance: the class layout and the knowledge they were learnt
under (issue 12; alpha was recorded already).

Existing sets are filled in from the first run that learnt into them: the layout its config
names (every store before this revision used the paper's five features, with the bins of that
config) and the knowledge digest of its batch. A set no run learnt into (imported) stays NULL,
"not recorded", which every use accepts and the first learning run records.

The layout is computed by delibctl's own code (``perception.layout_of``) rather than a copy
frozen here, because what the refusal compares is exactly what that code describes; a config
it cannot read (a setting since removed) leaves the set unrecorded rather than guessed.

Revision ID: 0005
Revises: 0004
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | Sequence[str] | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("profile_sets") as batch:
        batch.add_column(sa.Column("layout_json", sa.Text(), nullable=True))
        batch.add_column(sa.Column("knowledge_digest", sa.String(64), nullable=True))
    conn = op.get_bind()
    sets = conn.execute(sa.text("SELECT id, name FROM profile_sets")).all()
    for set_id, name in sets:
        first = conn.execute(
            sa.text(
                "SELECT r.config_json, s.config_json FROM runs r LEFT JOIN studies s ON s.id = r.study_id "
                "WHERE r.profile_set = :name AND r.learn ORDER BY r.id LIMIT 1"
            ),
            {"name": name},
        ).first()
        if first is None:
            continue
        layout, knowledge = _layout(first[0]), _knowledge(first[1])
        conn.execute(
            sa.text("UPDATE profile_sets SET layout_json = :layout, knowledge_digest = :knowledge WHERE id = :id"),
            {"layout": layout, "knowledge": knowledge, "id": set_id},
        )


def _layout(run_config: str) -> str | None:
    from delibctl.config import from_mapping
    from delibctl.perception.layout import layout_of

    try:
        data: Any = json.loads(run_config)
        data = data["config"] if "config" in data and "format" in data else data
        # Every store before this revision classified by the paper's five features: a config
        # that names none is read as them, not as whatever the defaults are today (issue 26
        # added the arrival feature to the defaults).
        perception = data.get("perception", {})
        if "features" not in perception:
            data = {**data, "perception": {**perception, "features": ["distance", "speed", "wall", "object", "direction"]}}
        cfg = from_mapping(data)
        return json.dumps(layout_of(cfg.perception, cfg.world).describe(), sort_keys=True)
    except Exception:  # unreadable by this version: not recorded, never guessed
        return None


def _knowledge(study_config: str | None) -> str | None:
    try:
        digest = json.loads(study_config or "{}").get("knowledge_digest")
    except ValueError:
        return None
    return digest if isinstance(digest, str) else None


def downgrade() -> None:
    # delibctl never downgrades a database: restore the backup `delibctl db upgrade` made.
    raise NotImplementedError("delibctl does not support schema downgrades")
