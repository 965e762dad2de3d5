"""The notebook API answers what the commands answer (issue 28): summary, compare and report say
what `delibctl report` says, train and evaluate return their result table, runs carry their
settings, and the module shows only its API."""

from __future__ import annotations

import inspect
import json
import pydoc
import traceback
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from shared_stores import shared_store
from support import cli, ok

from delibctl import api

A, B = "evaluate-coordinated-mine-s1", "evaluate-quantitative-s1"


@pytest.fixture(scope="module")
def stored(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """A store with a tiny study, two train batches (alpha 0.1 and 0.2) and two evaluate
    batches on the same scenes, made through the API where it can."""
    root = tmp_path_factory.mktemp("api")
    db = root / "api.db"
    shared_store(tmp_path_factory, "tiny", db)
    store = api.open_store(db)
    made = {"binary": api.train(store, "binary", trials=3, profiles="mine"),
            "other": api.train(store, "qualitative", trials=2, profiles="faster",
                               config=api.DEFAULT.replace("learning", alpha=0.2)),
            A: api.evaluate(store, "coordinated", profiles="mine", runs=2, trials=2),
            B: api.evaluate(store, "quantitative", runs=2, trials=2)}
    yield {"db": db, "root": root, "store": store, **made}
    store.close()


def report_json(db: Path, *names: str) -> dict[str, Any]:
    out = Path(str(db) + "-cli-" + "-".join(names).replace(":", "_"))
    result = ok(cli(db, "report", *(a for n in names for a in ("--study", n)), "-o", str(out), "--json"))
    return json.loads(result.stdout)


# --------------------------------------------------------------------------- the module's face

def test_dir_shows_the_api_and_nothing_it_is_made_of() -> None:
    public = [n for n in dir(api) if not n.startswith("_")]
    assert public == sorted(api.__all__)
    made_of = {"Any", "Path", "TYPE_CHECKING", "asdict", "Sequence", "annotations",
               "stored", "running", "answers"}
    assert not made_of & set(public)
    for name in api.__all__:
        assert getattr(api, name) is not None, name


def test_every_name_of_the_api_is_on_its_page() -> None:
    page = (Path(__file__).resolve().parents[1] / "docs" / "api.md").read_text(encoding="utf-8")
    assert [n for n in api.__all__ if f"api.{n}" not in page] == []


def test_signatures_and_help_are_compact() -> None:
    for name in api.__all__:
        thing = getattr(api, name)
        if inspect.isfunction(thing):
            shown = str(inspect.signature(thing))
            assert len(shown) < 320 and "Config(" not in shown, (name, shown)
    assert len(pydoc.render_doc(api.evaluate, renderer=pydoc.plaintext)) < 1200


# --------------------------------------------------------------------------- train and evaluate

def test_evaluate_returns_its_result_table_with_intervals(stored: dict[str, Any]) -> None:
    result = stored[A]
    assert (result.name, result.kind) == (A, "evaluate")
    assert result["batch"] == A and result["runs"] is result.runs  # the keys of the dict it was
    (row,) = [r for r in result.table if r["row"] == "selector"]
    per_run = [100 * r["intercepted"] / r["trials"] for r in result.runs]
    assert row["selector"] == "coordinated" and row["runs"] == 2 and row["trials"] == 4
    assert row["interceptions_pct"] == pytest.approx(sum(per_run) / len(per_run))
    assert row["interceptions_pct_low"] <= row["interceptions_pct"] <= row["interceptions_pct_high"]
    assert row["goals_conceded"] == sum(r["goals"] for r in result.runs)
    assert result.table == api.summary(stored["store"], A)
    pytest.importorskip("pandas")
    assert list(result.frame()["selector"]) == [r["selector"] for r in result.table]


def test_train_returns_the_training_table(stored: dict[str, Any]) -> None:
    (row,) = stored["binary"].table
    assert row["process"] == "binary" and row["trials"] == 3 == stored["binary"].runs[0]["trials"]
    assert row["interceptions_pct_low"] <= row["interceptions_pct"] <= row["interceptions_pct_high"]


# --------------------------------------------------------------------------- what report says

def test_summary_is_what_report_prints_of_a_study(stored: dict[str, Any]) -> None:
    printed = report_json(stored["db"], "tiny")
    rows = api.summary(stored["store"], "tiny")
    selectors = {r["selector"]: r for r in rows if r["row"] == "selector"}
    assert set(selectors) == set(printed["experiment2"])
    for name, s in printed["experiment2"].items():
        iv = s["interceptions_pct"]
        got = selectors[name]
        assert (got["interceptions_pct"], got["interceptions_pct_low"], got["interceptions_pct_high"]) == (
            iv["mean"], iv["low"], iv["high"]), name
        assert got["reasoning_ms_per_100_high"] == s["reasoning_ms_per_100"]["high"]
    assert [r["row"] for r in rows if r["row"] != "selector"] == ["ceiling", "sbs", "vbs"]
    claims = api.summary(stored["store"], "tiny", "claims")
    assert [(c["claim"], c["verdict"]) for c in claims] == [(c["claim"], c["verdict"])
                                                             for c in printed["claims"]]


def test_summary_of_batches_and_as_a_frame(stored: dict[str, Any]) -> None:
    store = stored["store"]
    runs = api.summary(store, A, "runs")
    assert [r["run"] for r in runs] == [1, 2]
    curve = api.summary(store, "train-binary-mine-s1", "learning_curve")
    assert curve and {c["process"] for c in curve} == {"binary"}
    pd = pytest.importorskip("pandas")
    frame = api.summary(store, "tiny", as_frame=True)
    assert isinstance(frame, pd.DataFrame)
    assert {"interceptions_pct_low", "interceptions_pct_high", "replicate"} <= set(frame.columns)


def test_compare_is_what_report_tests(stored: dict[str, Any]) -> None:
    printed = report_json(stored["db"], A, B)
    (test,) = api.compare(stored["store"], A, B)
    (want,) = printed["tests"]
    assert (test["a_selector"], test["b_selector"], test["paired_runs"]) == ("coordinated", "quantitative", 2)
    assert test["alternative"] == want["alternative"] == "two-sided"
    assert test["interceptions_p"] == want["interceptions_p"] and test["time_p"] == want["time_p"]
    assert test["time_ratio"] == want["time_ratio"]
    assert test["interceptions_diff_low"] == want["interceptions_diff_ci"]["low"]
    md = (Path(str(stored["db"]) + f"-cli-{A}-{B}") / "report.md").read_text(encoding="utf-8")
    assert f"interceptions: {test['interceptions_verdict']}; time: {test['time_verdict']}" in md
    side = api.compare(stored["store"], "tiny", B, table="selectors")
    pairs = {(r["subject"], r["selector"]) for r in side if r["row"] == "selector"}
    assert {("tiny", "quantitative"), (B, "quantitative")} <= pairs


def test_report_writes_what_the_command_writes(stored: dict[str, Any]) -> None:
    out = stored["root"] / "api-report"
    written = api.report(stored["store"], A, out)
    assert written == sorted(out.iterdir()) and out / "report.md" in written and out / "runs.png" in written
    by_cli = Path(str(stored["db"]) + f"-cli-{A}")
    report_json(stored["db"], A)
    mine, commands = ((d / "report.md").read_text(encoding="utf-8") for d in (out, by_cli))
    assert mine == commands
    again = api.report(stored["store"], [A, B], stored["root"] / "api-comparison")
    assert stored["root"] / "api-comparison" / "comparison_interceptions.png" in again


# --------------------------------------------------------------------------- runs and their settings

def test_runs_carry_the_settings_that_differ(stored: dict[str, Any]) -> None:
    store = stored["store"]
    everything = api.runs(store)
    alphas = {r["name"].split("/")[0]: r["config.learning.alpha"] for r in everything}
    assert alphas["train-qualitative-faster-s1"] == 0.2 and alphas[A] == 0.1
    assert "config.world.dt" not in everything[0]  # the same in every run: not a column by default
    one = api.runs(store, A)
    assert not [k for k in one[0] if k.startswith("config.")]  # one batch: one config
    assert [r["plan.stream"] for r in one] == [1, 2]
    full = api.runs(store, A, settings="all")
    assert full[0]["config.world.dt"] == api.DEFAULT.world.dt and full[0]["config.learning.alpha"] == 0.1
    assert not [k for k in api.runs(store, A, settings="none")[0] if "." in k]


# --------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("call", [
    lambda s: api.summary(s, "nope"),
    lambda s: api.compare(s, A, "nope"),
    lambda s: api.summary(s, "tiny:exp1"),  # a study's part: reported with its study
    lambda s: api.runs(s, "nope"),
    lambda s: api.trials(s, "nope"),
], ids=["summary", "compare", "part", "runs", "trials"])
def test_a_name_the_store_lacks_is_one_line(stored: dict[str, Any], call: Any) -> None:
    with pytest.raises(api.StoreError) as caught:
        call(stored["store"])
    message = str(caught.value)
    assert "\n" not in message and ("nope" in message or "tiny:exp1" in message)
    error = caught.value
    assert error.__cause__ is None and (error.__context__ is None or error.__suppress_context__)
    assert not [f for f in traceback.extract_tb(caught.value.__traceback__) if "sqlalchemy" in f.filename]


def test_bad_arguments_say_what_would_do(stored: dict[str, Any], tmp_path: Path) -> None:
    store = stored["store"]
    with pytest.raises(ValueError, match="'selectors', 'claims'"):
        api.summary(store, "tiny", "nope")
    with pytest.raises(ValueError, match="more than once"):
        api.compare(store, A, A)
    with pytest.raises(ValueError, match="'differ', 'all' or 'none'"):
        api.runs(store, settings="some")
    with pytest.raises(api.StoreError):
        api.report(store, "nope", tmp_path / "never")
    assert not (tmp_path / "never").exists()  # nothing written
