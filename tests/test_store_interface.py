"""The storage interface: what a store promises, how one is chosen, and the one-learner rule
written so that it holds on any SQL database."""

from __future__ import annotations

import ast
import inspect
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import select
from sqlalchemy.dialects import postgresql, sqlite

from delibctl.coordination.provenance import Provenance
from delibctl.store import StoreError, open_store, resolve_url
from delibctl.store.interface import ExperienceStore
from delibctl.store.models import ProfileSet
from delibctl.store.rows import ensure_set
from delibctl.store.sqlstore import Store

ROOT = Path(__file__).resolve().parents[1]
STORE = ROOT / "delibctl" / "store"


def _public(cls: type) -> dict[str, Any]:
    return {n: f for n, f in inspect.getmembers(cls, inspect.isfunction) if not n.startswith("_")}


def test_the_sql_store_implements_every_method_of_the_interface_with_its_signature() -> None:
    promised = _public(ExperienceStore)
    have = _public(Store)
    assert sorted(promised) == sorted(have)  # and callers use no method the interface leaves out
    for name, f in promised.items():
        assert inspect.signature(f) == inspect.signature(have[name]), name


def test_a_store_is_chosen_by_the_url_scheme(tmp_path: Path) -> None:
    with open_store(resolve_url(str(tmp_path / "a.db")), create=True) as store:
        assert isinstance(store, Store)


def test_an_unknown_scheme_is_one_line_naming_the_schemes_supported() -> None:
    with pytest.raises(StoreError) as exc:
        open_store("nonsense://x", create=False)
    assert str(exc.value) == (
        "unknown kind of database 'nonsense' in nonsense://x (delibctl stores in: sqlite, postgresql+psycopg)"
    )


def test_the_set_row_is_locked_for_update_on_postgresql_and_sqlite_needs_no_lock() -> None:
    q = select(ProfileSet.id).where(ProfileSet.name == "s").with_for_update()
    assert str(q.compile(dialect=postgresql.dialect())).endswith("FOR UPDATE")
    assert "FOR UPDATE" not in str(q.compile(dialect=sqlite.dialect()))  # BEGIN IMMEDIATE serialises


def test_creating_a_set_another_writer_just_created_reads_theirs_and_makes_no_second_row(tmp_path: Path) -> None:
    with Store.open(resolve_url(str(tmp_path / "a.db")), create=True) as store:
        theirs = store.ensure_profile_set("s", Provenance(alpha=0.25), learning=True)
        with store._write() as s:
            real = s.execute
            calls = 0

            def first_read_misses(*args: Any, **kw: Any) -> Any:
                nonlocal calls
                calls += 1
                result = real(*args, **kw)
                return type("Miss", (), {"first": lambda self: None})() if calls == 1 else result

            s.execute = first_read_misses  # type: ignore[method-assign]
            assert ensure_set(s, "s", None) == theirs
        assert [n for n, _, _ in store.profile_set_names()] == ["s"]


def _store_imports() -> dict[str, set[str]]:
    """Each module of delibctl/store -> the modules of delibctl/store it imports: at the top, in
    a function (at run time) or for the type checker alike, since each is a dependence."""
    modules = {p.stem: p for p in STORE.glob("*.py") if p.stem != "__init__"}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module:
                targets |= {node.module, *(f"{node.module}.{a.name}" for a in node.names)}
            elif isinstance(node, ast.Import):
                targets |= {a.name for a in node.names}
        graph[name] = {t.rpartition(".")[2] for t in targets if t.startswith("delibctl.store.")} & set(modules) - {name}
    return graph


def test_the_store_modules_do_not_import_each_other_in_a_cycle() -> None:
    """No module of the store imports one that imports it back, not even at run time or for the
    type checker: the interface needs only the records, which need nothing of the store's."""
    graph = _store_imports()
    assert graph["interface"] <= {"records"} and graph["records"] == set()

    def reaches(start: str, goal: str, seen: set[str]) -> bool:
        return any(n == goal or (n not in seen and reaches(n, goal, seen | {n})) for n in graph[start])

    assert [m for m in sorted(graph) if reaches(m, m, {m})] == []
    # queries, profilesets, rows, learners, engine, versions and errors never import the SQL
    # store.
    for name in ("errors", "records", "engine", "versions", "rows", "learners", "queries", "profilesets", "interface",
                 "merge"):
        assert "sqlstore" not in graph[name], name


def test_callers_typed_against_the_interface_import_no_database_code() -> None:
    code = ("import sys, delibctl.api, delibctl.experiments.batch, delibctl.experiments.subjects, "
            "delibctl.report.build, delibctl.cli.store_access; print('sqlalchemy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
