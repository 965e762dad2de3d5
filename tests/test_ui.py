"""delibctl ui through Starlette's TestClient: every page renders from a tiny stored study, a
hostile name is text, unknown paths and traversal are 404, a token is required off loopback,
and requesting every page changes nothing in the store (its fingerprint, the file's bytes)."""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import quote

import pytest

pytest.importorskip("starlette", reason="delibctl ui's tests need its extra: pip install 'delibctl[ui]'")
pytest.importorskip("httpx", reason="Starlette's TestClient needs httpx: pip install 'delibctl[test]'")

import warnings

with warnings.catch_warnings():  # Starlette 1.x prefers httpx2 for its TestClient; httpx still works
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient

from shared_stores import shared_store
from support import TINY_STUDY, cli, ok, run_ok

HOSTILE = "<script>alert(1)</script>"


@pytest.fixture(scope="module")
def stored(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store with a tiny reproduce study, a coordinated evaluate batch with a hostile name
    learning from its profiles, and a train batch; every connection closed (WAL checkpointed)."""
    folder = tmp_path_factory.mktemp("ui")
    db = folder / "ui.db"
    shared_store(tmp_path_factory, "tiny", db)
    run_ok(db, "evaluate", "--selector", "coordinated", "--profiles", "tiny", "--runs", "2", "--trials", "2",
           "--name", HOSTILE)
    run_ok(db, "train", "--trials", "2", "--process", "binary", "--profiles", "mine", "--name", "t1")
    # Everything into the main file (sqlite3 itself, to checkpoint): its bytes are then the whole store.
    import sqlite3

    with sqlite3.connect(db) as conn:
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    conn.close()
    return db


def open_ro(db: Path | str) -> Any:
    from delibctl.store import open_store, resolve_url

    return open_store(resolve_url(str(db)), create=False, read_only=True)


@pytest.fixture(scope="module")
def client(stored: Path) -> Iterator[TestClient]:
    from delibctl.ui.app import build_app

    store = open_ro(stored)
    with TestClient(build_app(store, hosts=("testserver",), title="ui.db"), raise_server_exceptions=True) as c:
        yield c
    store.close()


def q(value: str) -> str:
    return quote(value, safe="")


def pages(db: Path) -> list[str]:
    """Every page and picture a user can reach in this store."""
    from delibctl.experiments.subjects import listing
    from delibctl.ui import figures as uf

    store = open_ro(db)
    try:
        names = [i.name for i in store.list_studies()]
        subjects = [s.name for s in listing(store)]
        runs = [r.id for r in store.list_runs()]
        figures = [(s, f) for s in subjects for f in uf.figures_of(uf.summary_of(store, s))]
        compared = uf.comparison_figures(uf.comparison_of(store, subjects[:2]))
        sets = [n for n, _e, _s in store.profile_set_names()]
    finally:
        store.close()
    a, b = q(subjects[0]), q(subjects[1])
    return (["/", "/profiles", "/compare", f"/compare?a={a}&b={b}", "/api/progress", "/static/ui.css", "/static/ui.js"]
            + [f"/study?name={q(n)}" for n in names] + [f"/api/progress?study={q(n)}" for n in names]
            + [f"/run?id={r}" for r in runs] + [f"/figure.png?study={q(s)}&name={q(f)}" for s, f in figures]
            + [f"/compare.png?a={a}&b={b}&name={q(f)}" for f in compared]
            + [f"/profile?name={q(n)}" for n in sets] + [f"/profile.png?name={q(n)}" for n in sets])


def test_every_page_renders_from_a_tiny_study(client: TestClient, stored: Path) -> None:
    everything = pages(stored)
    assert len([p for p in everything if p.startswith("/figure.png")]) >= 8  # the study's 5, the batches' 3
    for path in everything:
        r = client.get(path)
        assert r.status_code == 200, (path, r.text[:300])
        if ".png?" in path:
            assert r.headers["content-type"] == "image/png" and r.content.startswith(b"\x89PNG"), path
        elif "/api/" in path:
            json.loads(r.text)
        elif "/static/" not in path:
            assert r.text.startswith("<!doctype html>"), path
    study = client.get("/study?name=tiny").text
    assert "the paper&#39;s claims" in study and "experiment 2 (tiny)" in study  # the report's tables
    assert "tiny:exp2:coordinated" in study  # its parts, linked
    index = client.get("/").text
    for name in ("tiny", "t1", "completed", "study", "evaluate", "train"):
        assert name in index


def test_a_train_whose_later_processes_have_no_run_yet_counts_every_planned_trial(tmp_path: Path) -> None:
    """While `train --process all` runs its first process, the rows of its later ones do not
    exist: the row's total is the batch's plan (3 x 2 trials), not the first run's 2."""
    from delibctl.store import open_store
    from delibctl.ui import views

    db = tmp_path / "t.db"
    run_ok(db, "train", "--process", "all", "--trials", "2", "--name", "all3", "--workers", "1")
    with open_store(f"sqlite:///{db}", create=False) as store:
        info = store.find_study("all3")
        assert info is not None
        runs = store.list_runs(study="all3")
        assert [r.trials_planned for r in runs] == [2, 2, 2]
        first = views.row_of(store, info, runs[:1]).progress
        assert (first.done, first.planned) == (2, 6)
        whole = views.row_of(store, info, runs).progress
        assert (whole.done, whole.planned) == (6, 6)
        polled = views.progress(store, "all3")
        assert (polled["done"], polled["planned"]) == (6, 6)


def test_a_hostile_name_is_text_never_markup(client: TestClient) -> None:
    escaped = "&lt;script&gt;alert(1)&lt;/script&gt;"
    for path in ("/", f"/study?name={q(HOSTILE)}", f"/compare?a=tiny&b={q(HOSTILE)}", "/compare", "/run?id=" +
                 str(client.get(f"/api/progress?study={q(HOSTILE)}").json()["runs"][0]["id"])):
        page = client.get(path)
        assert page.status_code == 200, path
        assert HOSTILE not in page.text, path
        assert escaped in page.text, path
        # The only scripts a page loads are the server's own file.
        assert re.findall(r"<script[^>]*>", page.text) == ['<script src="/static/ui.js" defer>'], path
        assert "script-src 'self'" in page.headers["content-security-policy"]
    assert client.get(f"/api/progress?study={q(HOSTILE)}").json()["study"] == HOSTILE


def test_tags_notes_and_archive_show_and_filter_as_studies_list_does(tmp_path: Path) -> None:
    from delibctl.ui.app import build_app

    db = tmp_path / "tags.db"
    for name in ("kept", "other", "old"):
        run_ok(db, "train", "--trials", "1", "--process", "binary", "--profiles", name, "--name", name)
    run_ok(db, "batches", "tag", "kept", "paper", "exp=1")
    run_ok(db, "batches", "note", "kept", HOSTILE + " first try")
    run_ok(db, "batches", "archive", "old")
    store = open_ro(db)
    try:
        with TestClient(build_app(store, hosts=("testserver",), title="tags.db")) as c:
            index = c.get("/").text
            assert 'href="/?tag=exp%3D1"' in index and ">paper</a>" in index  # chips link to the filter
            assert 'data-row="other"' in index and 'data-row="old"' not in index  # archived: hidden
            assert "1 archived not shown" in index
            every = c.get("/?all=1").text
            assert 'data-row="old"' in every and ">archived</span>" in every
            only = c.get("/?tag=exp=1").text
            assert 'data-row="kept"' in only and 'data-row="other"' not in only
            assert "No row carries that tag" in c.get("/?tag=nothing").text
            page = c.get("/study?name=kept").text
            assert HOSTILE not in page and "&lt;script&gt;alert(1)&lt;/script&gt; first try" in page
            assert ">exp=1</a>" in page
            # The run page says where the run ran, as `runs show` does (issue 28's provenance).
            import platform
            import socket

            (run,) = store.list_runs(study="kept")
            shown = c.get(f"/run?id={run.id}").text
            assert socket.gethostname() in shown and platform.python_version() in shown
    finally:
        store.close()


@pytest.mark.parametrize("path", [
    "/nope", "/static/nope.css", "/static/../../etc/passwd", "/static/..%2F..%2Fetc%2Fpasswd",
    "/static/%2e%2e/%2e%2e/etc/passwd", "/static/%2e%2e%2f%2e%2e%2fetc%2fpasswd", "/static/..%5c..%5cetc%5cpasswd",
    "/static//etc/passwd", "/%2e%2e/%2e%2e/etc/passwd", "/study?name=..%2F..%2Fetc%2Fpasswd", "/study",
    "/figure.png?study=tiny&name=..%2F..%2Fetc%2Fpasswd", "/figure.png?study=tiny&name=report.md",
    "/run?id=999999", "/profile?name=nope", "/compare?a=tiny&b=nope", "/api/progress?study=nope",
])
def test_unknown_paths_and_traversal_are_404(client: TestClient, path: str) -> None:
    r = client.get(path)
    assert r.status_code == 404, (path, r.status_code)
    assert "root:" not in r.text


def test_only_get_is_served(client: TestClient) -> None:
    for method in ("POST", "PUT", "DELETE", "PATCH"):
        assert client.request(method, "/").status_code == 405
    assert client.head("/").status_code == 200


def test_progress_endpoint_counts_the_stored_trials(client: TestClient, stored: Path) -> None:
    from delibctl.store import open_store, resolve_url

    data = client.get(f"/api/progress?study={q(HOSTILE)}").json()
    assert [r["done"] for r in data["runs"]] == [2, 2] and data["done"] == 4 and data["planned"] == 4
    assert {r["status"] for r in data["runs"]} == {"completed"} and not any(r["stale"] for r in data["runs"])
    everything = client.get("/api/progress").json()["rows"]
    with open_store(resolve_url(str(stored)), create=False) as store:
        study_trials = sum(r.trials_done for r in store.list_runs(study="tiny", parts=True))
    assert everything["tiny"]["done"] == study_trials > 0
    assert everything["t1"] == {"status": "completed", "done": 2, "planned": 2, "pct": 100.0,
                                "statuses": {"completed": 1}}


def _fingerprint(db: Path) -> str:
    return ok(cli(db, "db", "fingerprint", "--json")).stdout


def _file_state(db: Path) -> tuple[bytes, int]:
    return db.read_bytes(), os.stat(db).st_mtime_ns


def test_no_page_writes_to_the_store(stored: Path) -> None:
    """The fingerprint and the file's bytes and mtime are the same after every page was asked for."""
    from delibctl.ui.app import build_app

    everything = pages(stored)
    before, state = _fingerprint(stored), _file_state(stored)
    store = open_ro(stored)
    try:
        with TestClient(build_app(store, hosts=("testserver",))) as c:
            for path in everything:
                assert c.get(path).status_code == 200, path
    finally:
        store.close()
    assert _file_state(stored) == state
    assert _fingerprint(stored) == before


def test_the_read_only_store_refuses_writes_and_creates_nothing(stored: Path, tmp_path: Path) -> None:
    from delibctl.store import StoreError, open_store, resolve_url

    store = open_ro(stored)
    try:
        run = store.list_runs()[0]
        with pytest.raises(StoreError, match="read-only"):
            store.heartbeat(run.id)
        with pytest.raises(StoreError, match="read-only"):
            store.set_run_status(run.id, "failed")
    finally:
        store.close()
    missing = tmp_path / "missing.db"
    with pytest.raises(StoreError, match="no database at"):
        open_store(resolve_url(str(missing)), create=True, read_only=True)
    assert not missing.exists()
    r = cli(missing, "ui", "--port", "0")
    assert r.exit_code == 2 and r.output.strip().startswith("error: no database at") and len(r.output.strip().splitlines()) == 1
    assert not missing.exists()


def test_a_reader_sees_a_writers_commits(stored: Path, tmp_path: Path) -> None:
    """WAL: the read-only connection, opened before the writer commits, sees its trials at once."""
    import sqlite3

    db = tmp_path / "copy.db"
    source, copy = sqlite3.connect(f"file:{stored}?mode=ro", uri=True), sqlite3.connect(db)
    source.backup(copy)  # through the WAL, whatever is in it
    source.close()
    copy.close()
    from delibctl.ui.app import build_app

    store = open_ro(db)
    try:
        with TestClient(build_app(store, hosts=("testserver",))) as c:
            assert c.get("/api/progress?study=t2").status_code == 404
            run_ok(db, "train", "--trials", "2", "--process", "binary", "--profiles", "mine2", "--name", "t2")
            assert c.get("/api/progress?study=t2").json()["done"] == 2
    finally:
        store.close()


def test_off_loopback_a_token_is_required(stored: Path) -> None:
    from delibctl.ui.app import build_app

    store = open_ro(stored)
    try:
        with TestClient(build_app(store, token="s3cret", cookie="delibctl_ui_1")) as c:
            assert c.get("/").status_code == 403
            assert c.get("/api/progress").status_code == 403
            assert c.get("/static/ui.css").status_code == 403
            assert c.get("/?token=wrong").status_code == 403
            assert c.get("/", headers={"cookie": "delibctl_ui_1=wrong"}).status_code == 403
            first = c.get("/study?name=tiny&token=s3cret", follow_redirects=False)
            assert first.status_code == 303 and first.headers["location"] == "/study?name=tiny"  # the token leaves the URL
            assert "HttpOnly" in first.headers["set-cookie"] and "SameSite=Strict" in first.headers["set-cookie"]
            assert c.get("/study?name=tiny").status_code == 200  # the cookie carries it from now on
            assert c.get("/api/progress").status_code == 200
    finally:
        store.close()


def test_on_loopback_other_host_names_are_refused(client: TestClient) -> None:
    """A page elsewhere whose name is rebound to 127.0.0.1 sends its own Host: refused."""
    assert client.get("/", headers={"host": "evil.example:8765"}).status_code == 400
    assert client.get("/", headers={"host": "testserver"}).status_code == 200


def test_binding_and_tokens() -> None:
    from delibctl.ui.security import is_loopback
    from delibctl.ui.serve import bind

    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1") and is_loopback("127.0.0.2")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.2") and not is_loopback("myhost")
    bound = bind("127.0.0.1", 0)
    try:
        assert bound.port > 0 and bound.sock.getsockname()[0] == "127.0.0.1"
        assert bound.url(None) == f"http://127.0.0.1:{bound.port}/"
        assert bound.url("abc") == f"http://127.0.0.1:{bound.port}/?token=abc"
    finally:
        bound.sock.close()


def test_the_command_defaults_to_loopback_and_a_token_elsewhere() -> None:
    import typer

    from delibctl.cli.app import app

    command = typer.main.get_command(app).commands["ui"]  # type: ignore[attr-defined]
    options = {p.name: p for p in command.params}
    assert options["host"].default == "127.0.0.1"
    r = cli("/nonexistent/x.db", "ui", "--port", "70000")
    assert r.exit_code == 2 and "--port" in r.output and "65535" in r.output


def test_on_postgresql_the_view_is_read_only_too(postgres_url: str) -> None:
    """default_transaction_read_only: the server refuses a write; the pages leave the fingerprint as it was."""
    from delibctl.store import StoreError
    from delibctl.ui.app import build_app

    run_ok(postgres_url, "train", "--trials", "2", "--process", "binary", "--profiles", "pg", "--name", "pg")
    before = ok(cli(postgres_url, "db", "fingerprint", "--json")).stdout
    store = open_ro(postgres_url)
    try:
        with pytest.raises(StoreError, match="read-only transaction"):
            store.heartbeat(store.list_runs()[0].id)
        with TestClient(build_app(store, hosts=("testserver",))) as c:
            for path in ("/", "/study?name=pg", "/figure.png?study=pg&name=learning_curve.png", "/profiles",
                         "/profile?name=pg", "/profile.png?name=pg", "/api/progress?study=pg", "/run?id=1"):
                assert c.get(path).status_code == 200, path
    finally:
        store.close()
    assert ok(cli(postgres_url, "db", "fingerprint", "--json")).stdout == before


def test_without_the_extra_one_line_names_it(stored: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "uvicorn", None)  # import uvicorn now fails, as when not installed
    r = cli(stored, "ui", "--port", "0")
    assert r.exit_code == 2
    assert r.output == "error: delibctl ui needs its web stack (uvicorn is not installed): pip install 'delibctl[ui]'\n"


@pytest.mark.parametrize("signame, code", [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_signal_ends_it_in_one_line(stored: Path, signame: str, code: int) -> None:
    import signal
    import subprocess
    import sys
    import urllib.request

    proc = subprocess.Popen([sys.executable, "-m", "delibctl", "--db", str(stored), "ui", "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        url = re.search(r"http://127\.0\.0\.1:\d+/", line)
        assert url and "read-only" in line, line
        with urllib.request.urlopen(url.group(0) + "api/progress", timeout=30) as r:  # it serves
            assert json.loads(r.read())["rows"]["tiny"]["status"] == "completed"
        proc.send_signal(getattr(signal, signame))
        _out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "delibctl ui stopped", err


def test_off_loopback_the_command_makes_a_token_and_prints_it_once(stored: Path) -> None:
    import http.cookiejar
    import signal
    import subprocess
    import sys
    import urllib.error
    import urllib.request

    proc = subprocess.Popen([sys.executable, "-m", "delibctl", "--db", str(stored), "ui", "--host", "0.0.0.0", "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        found = re.search(r"http://0\.0\.0\.0:(\d+)/\?token=([\w-]{32,})$", line.strip())
        assert found, line
        port, token = found.groups()
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=30)
        assert refused.value.code == 403
        browser = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(http.cookiejar.CookieJar()))
        with browser.open(f"http://127.0.0.1:{port}/?token={token}", timeout=30) as r:  # redirected, with the cookie
            assert r.status == 200 and r.url == f"http://127.0.0.1:{port}/" and "Studies and batches" in r.read().decode()
        with browser.open(f"http://127.0.0.1:{port}/api/progress", timeout=30) as r:
            assert r.status == 200
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and token not in out + err  # printed once, in that first line only


@pytest.mark.slow
def test_every_kind_renders_sweeps_sensitivity_and_groups(tmp_path: Path) -> None:
    """A sweep, a sensitivity study and a group of replicates: their pages, parts and figures (~1 min)."""
    from delibctl.ui.app import build_app

    db = tmp_path / "kinds.db"
    (tmp_path / "tiny.toml").write_text(TINY_STUDY)
    run_ok(db, "reproduce", "--config", str(tmp_path / "tiny.toml"), "--name", "tiny")
    run_ok(db, "sweep", "sw", "--grid", "learning.alpha=0.1,0.3", "--config", str(tmp_path / "tiny.toml"))
    run_ok(db, "sensitivity", "--profiles", "tiny", "--noise", "0,0.1", "--missing", "0", "--runs", "2", "--trials", "2",
           "--name", "sens")
    run_ok(db, "reproduce", "--config", str(tmp_path / "tiny.toml"), "--replicates", "2", "--name", "grp")
    everything = pages(db)
    for name in ("sw", "sens", "grp"):
        assert f"/study?name={name}" in everything
        assert any(p.startswith(f"/figure.png?study={name}&") for p in everything), name
    store = open_ro(db)
    try:
        with TestClient(build_app(store, hosts=("testserver",))) as c:
            for path in everything:
                assert c.get(path).status_code == 200, path
            assert "sw@alpha=0.1" in c.get("/study?name=sw").text and "grp-r1" in c.get("/").text
    finally:
        store.close()


def test_each_kind_declares_figures_the_view_can_draw() -> None:
    """The web view asks a summary's kind for its figures (StudyKind.figures): every declared
    catalogue resolves to a function; the kinds that draw nothing say so by declaring none."""
    from delibctl.kinds.base import kind_of, load
    from delibctl.registry import STUDY_KINDS

    declared = {name: kind_of(name).figures_of for name in STUDY_KINDS.names()}
    assert {n for n, d in declared.items() if d} >= {"study", "group", "train", "evaluate", "sweep", "sensitivity"}
    assert all(callable(load(d)) for d in declared.values() if d)
    assert kind_of("seeds").figures({}) == {}
