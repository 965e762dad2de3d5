"""A store's results without what differs from one run of the same commands to the next.

Every trial, sample, profile, profile snapshot entry and run, by names and values: no row
ids, no timestamps, no wall-clock compute times (``wall_ms``), no package version. Two stores
built by the same commands from the same seeds hold the same results, sample for sample,
whatever the number of workers (on another machine, a different build of pymunk or numpy may
round differently, and the digests then tell you so): ``delibctl db fingerprint`` prints their
digests to compare, the parallel tests compare the rows, and benchmarks/results_hash.py
checks that an optimisation changed nothing.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Collection, Mapping, Sequence
from typing import Any

# Every text sort key is written ``key{C}``: nothing on SQLite (whose BINARY collation orders
# by code point), ``COLLATE "C"`` on PostgreSQL (whose default collation follows the server's
# locale, e.g. ignoring case and punctuation), so both list the rows in one order.
_QUERIES = {
    "trials": "SELECT r.name, t.trial_index, t.seed, t.outcome, t.duration_s, t.steps, t.extra_steps, t.modelled_ms, "
              "t.cycles, t.touched, t.goal_bound, t.reachable FROM trials t JOIN runs r ON t.run_id = {ROWS_OF} "
              "ORDER BY r.name{C}, t.trial_index",
    "samples": "SELECT r.name, t.trial_index, s.cycle, s.problem_class, s.process, s.budget_ms, s.error, s.reward, "
               "s.modelled_ms, s.exploration, s.acted FROM samples s JOIN trials t ON t.id = s.trial_id "
               "JOIN runs r ON t.run_id = {ROWS_OF} ORDER BY r.name{C}, t.trial_index, s.id",
    "profiles": "SELECT ps.name, p.problem_class, p.process, p.budget_ms, p.q, p.count FROM profiles p "
                "JOIN profile_sets ps ON ps.id = p.set_id ORDER BY ps.name{C}, p.problem_class, p.process{C}, p.budget_ms",
    "snapshots": "SELECT ps.label, ps.trials_done, e.problem_class, e.process, e.budget_ms, e.q, e.count "
                 "FROM snapshot_entries e JOIN profile_snapshots ps ON ps.id = e.snapshot_id "
                 "ORDER BY ps.label{C}, ps.trials_done, e.problem_class, e.process{C}, e.budget_ms",
    "runs": "SELECT name, kind, selector, status, trials_planned FROM runs ORDER BY name{C}",
}


# The run whose trial rows run r reads (store/reuse.py ROWS_OF, revision 0011): a run reading
# another's lists its source's rows under its own name, as the copies it replaces were listed.
_ROWS_OF = "COALESCE(r.source_run_id, r.id)"


def result_queries(dialect: str) -> dict[str, str]:
    """The result queries, by table, in the SQL of ``dialect`` (a SQLAlchemy dialect name)."""
    collate = ' COLLATE "C"' if dialect == "postgresql" else ""
    return {name: sql.format(C=collate, ROWS_OF=_ROWS_OF) for name, sql in _QUERIES.items()}


RESULT_QUERIES = result_queries("sqlite")


def canonical(value: Any) -> Any:
    """One value as every database gives it back: a boolean as SQLite's 0 or 1 (PostgreSQL
    returns True/False), -0.0 as 0.0 (SQLite stores it so; PostgreSQL keeps the sign), so
    equal results digest equally on either. A no-op on what SQLite returns."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, float):
        return value + 0.0  # -0.0 + 0.0 == +0.0; every other float unchanged
    return value


def digest_rows(rows: Sequence[Sequence[Any]]) -> str:
    """SHA-256 of the rows in order (the repr of a float is exact, so equal digests mean equal bits)."""
    h = hashlib.sha256()
    for row in rows:
        h.update(repr(tuple(row)).encode())
    return h.hexdigest()


def fingerprint(results: Mapping[str, Sequence[Sequence[Any]]]) -> dict[str, Any]:
    """Per table its row count and digest, and one digest of them all."""
    tables = {name: {"rows": len(rows), "sha256": digest_rows(rows)} for name, rows in results.items()}
    every = hashlib.sha256(json.dumps(tables, sort_keys=True).encode()).hexdigest()
    return {"tables": tables, "sha256": every}


def study_rows(
    results: Mapping[str, Sequence[Sequence[Any]]], runs: Collection[str], sets: Collection[str] = ()
) -> dict[str, list[tuple[Any, ...]]]:
    """The rows of :meth:`stored_results` that belong to some runs (a study's) and profile sets.

    What ``db merge`` promises is checked with this: a merged study's rows in the target equal
    its rows in the source (whatever else either store holds). Every table's rows name their
    run or set first (a snapshot by its label, ``<run>@N``); a start marker (``(reset)``,
    ``(import)``) names neither and its ``trials_done`` is a row id, so markers are left out
    (`db check` verifies them: profiles = replay of samples from the last marker).
    """
    runs, sets = set(runs), set(sets)
    out: dict[str, list[tuple[Any, ...]]] = {}
    for table, rows in results.items():
        if table == "profiles":
            keep = [tuple(r) for r in rows if r[0] in sets]
        elif table == "snapshots":
            keep = [tuple(r) for r in rows if r[1] >= 0 and str(r[0]).rpartition("@")[0] in runs]
        else:
            keep = [tuple(r) for r in rows if r[0] in runs]
        out[table] = keep
    return out
