"""delibctl ui in a real browser: Debian's headless chromium driven by Playwright (the system
executable, never a downloaded one) opens the page the real `delibctl ui --port 0` serves,
follows studies -> batch -> run by clicking, watches a running batch's count go up while a
`delibctl train` writes beside it, opens a comparison, and saves screenshots (into the test's
tmp dir, and into $DELIBCTL_UI_SCREENSHOTS when set). No console error, and no request to
anything but the loopback server."""

from __future__ import annotations

import os
import re
import shutil
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import pytest
from shared_stores import shared_store
from support import run_ok

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
DEADLINE_S = 60.0
# Every image of the page has loaded (a figure is drawn when asked for: lazily, then in ~0.2 s).
LOADED = "[...document.images].every(i => i.complete && i.naturalWidth > 0)"

if not CHROMIUM.exists():
    pytest.skip(f"no chromium at {CHROMIUM} (apt-get install chromium; .ci/run does)", allow_module_level=True)
pytest.importorskip("playwright.sync_api", reason="no playwright for Python (pip install 'delibctl[test]')")
pytest.importorskip("starlette", reason="delibctl ui's extra is not installed (pip install 'delibctl[ui]')")

from playwright.sync_api import Page, sync_playwright


def delibctl(*args: str, **kwargs: Any) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "delibctl", *args], text=True, **kwargs)


def wait_for(condition: Any, what: str, deadline_s: float = DEADLINE_S) -> Any:
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {deadline_s:.0f} s waiting for {what}")


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("browser")
    db = folder / "ui.db"
    shared_store(tmp_path_factory, "tiny", db)
    run_ok(db, "evaluate", "--selector", "quantitative", "--runs", "2", "--trials", "2", "--name", "quant")
    run_ok(db, "batches", "tag", "tiny", "paper", "seeds=1")
    run_ok(db, "batches", "note", "tiny", "the tiny config: every part, briefly")
    return db


@pytest.fixture(scope="module")
def server(store: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """The real command on a free port; its URL, read from the one line it prints."""
    log = tmp_path_factory.mktemp("server") / "stderr.txt"
    with log.open("w") as err:
        proc = delibctl("--db", str(store), "ui", "--port", "0", "--refresh", "0.2", stdout=subprocess.PIPE, stderr=err)
        try:
            assert proc.stdout is not None
            line = proc.stdout.readline()
            found = re.search(r"http://127\.0\.0\.1:\d+/", line)
            assert found, (line, log.read_text())
            yield found.group(0)
        finally:
            proc.terminate()
            code = proc.wait(timeout=30)
    said = log.read_text()
    assert code == 143 and "Traceback" not in said and said.strip().endswith("delibctl ui stopped"), (code, said)


@pytest.fixture()
def page(tmp_path: Path, server: str) -> Iterator[Page]:
    """A page of a fresh browser profile; afterwards, no console error and no request off loopback."""
    errors: list[str] = []
    hosts: set[str] = set()
    with sync_playwright() as p:
        browser = p.chromium.launch_persistent_context(str(tmp_path / "profile"), executable_path=str(CHROMIUM),
                                                       headless=True, args=ARGS, viewport={"width": 1400, "height": 900})
        try:
            tab = browser.new_page()
            tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            tab.on("pageerror", lambda e: errors.append(str(e)))
            tab.on("request", lambda r: hosts.add(urlsplit(r.url).hostname or r.url))
            yield tab
        finally:
            browser.close()
    assert errors == [], errors
    assert hosts <= {"127.0.0.1"}, hosts


def shot(page: Page, tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    page.screenshot(path=str(path), full_page=True)
    target = os.environ.get("DELIBCTL_UI_SCREENSHOTS")
    if target:
        Path(target).mkdir(parents=True, exist_ok=True)
        shutil.copy(path, Path(target) / name)


def test_studies_then_batch_then_run_by_clicking(page: Page, server: str, tmp_path: Path) -> None:
    page.goto(server)
    assert page.locator("#studies tr[data-row='tiny'] .badge").inner_text() == "completed"
    shot(page, tmp_path, "studies.png")
    # A tag is a link to the rows carrying it, as `studies list --tag` filters.
    page.locator("#studies tr[data-row='tiny'] a.tag", has_text="seeds=1").click()
    page.wait_for_url(re.compile(r"/\?tag=seeds%3D1$"))
    assert page.locator("#studies tr[data-row='tiny']").count() == 1
    assert page.locator("#studies tr[data-row='quant']").count() == 0
    page.goto(server)
    page.locator("#studies tr[data-row='tiny'] td.name a").click()
    page.wait_for_url(re.compile(r"/study\?name=tiny$"))
    assert "the paper's claims" in page.inner_text("main")
    page.locator("img").last.scroll_into_view_if_needed()
    wait_for(lambda: page.evaluate(LOADED), "the study's figures to load")
    shot(page, tmp_path, "study.png")
    page.locator("a", has_text="tiny:exp2:coordinated").first.click()
    page.wait_for_url(re.compile(r"/study\?name=tiny%3Aexp2%3Acoordinated$"))
    page.locator("#runs td.name a").first.click()
    page.wait_for_url(re.compile(r"/run\?id=\d+$"))
    assert "selector       coordinated" in page.inner_text("pre.facts")
    shot(page, tmp_path, "run.png")
    page.click("header nav >> text=profile sets")
    page.locator("td.name a", has_text="tiny").click()
    page.wait_for_url(re.compile(r"/profile\?name=tiny$"))
    wait_for(lambda: page.evaluate(LOADED), "the profile set's heatmap to load")
    shot(page, tmp_path, "profile.png")


def test_a_comparison(page: Page, server: str, tmp_path: Path) -> None:
    page.goto(server + "study?name=quant")
    page.select_option("form.compare select[name=b]", "tiny")
    page.click("form.compare button")
    page.wait_for_url(re.compile(r"/compare\?a=quant&b=tiny$"))
    assert "tests (two-sided, 5%)" in page.inner_text("main")
    assert page.locator("img").count() >= 3
    wait_for(lambda: page.evaluate(LOADED), "the comparison's figures to load")
    shot(page, tmp_path, "compare.png")


def test_a_running_batch_counts_up_without_a_reload(page: Page, server: str, store: Path, tmp_path: Path) -> None:
    """A train writing in another process: the page, never reloaded, shows its count rise, and
    its run turn interrupted when the trainer is stopped."""
    planned = 400  # far more than the test waits for: it is stopped once the count has risen
    trainer = delibctl("--db", str(store), "train", "--process", "binary", "--trials", str(planned), "--profiles",
                       "live", "--name", "live", stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        page.goto(server)
        # The batch appears once the trainer has recorded it; the studies page lists it on a reload.
        wait_for(lambda: (page.reload(), page.locator("tr[data-row='live']").count())[1], "the live batch to be listed")
        page.locator("tr[data-row='live'] td.name a").click()
        page.wait_for_url(re.compile(r"/study\?name=live$"))
        page.evaluate("window.__loaded = true")  # gone if the page reloaded

        def count() -> int:
            return int(page.inner_text("#total").split("/")[0])

        first = count()
        assert first < planned
        wait_for(lambda: count() > first, "the count to rise while the batch runs", 120)
        assert page.locator("h1 .badge").inner_text() == "running"
        assert page.locator("#runs .badge").inner_text() == "running"
        wait_for(lambda: page.evaluate(LOADED), "the batch's figure to load")
        shot(page, tmp_path, "running.png")
        trainer.terminate()
        assert trainer.wait(timeout=60) == 143, trainer.stderr.read() if trainer.stderr else ""
        try:
            wait_for(lambda: page.locator("#runs .badge").inner_text() == "interrupted", "the run to show interrupted")
        except AssertionError as exc:  # say whether the store or the page is behind
            stored = sqlite3.connect(f"file:{store}?mode=ro", uri=True).execute(
                "SELECT status FROM runs ORDER BY id DESC LIMIT 1").fetchone()
            raise AssertionError(f"{exc}; the page shows {page.locator('#runs .badge').inner_text()!r}, "
                                 f"the store's last run is {stored}") from None
        assert page.evaluate("window.__loaded === true")  # the same page all along
        shot(page, tmp_path, "interrupted.png")
    finally:
        if trainer.poll() is None:
            trainer.kill()
        trainer.wait(timeout=60)
