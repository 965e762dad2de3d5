"""train, evaluate, profiles and runs through the CLI, against a real SQLite store."""

import json
import sqlite3
from pathlib import Path

import pytest
from typer.testing import CliRunner

from delibctl.cli.app import app

runner = CliRunner()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    db = str(tmp_path_factory.mktemp("store") / "t.db")
    result = runner.invoke(app, ["--db", db, "train", "--process", "all", "--trials", "4", "--profiles", "p",
                                 "--seed", "3", "--workers", "1", "--json"])
    assert result.exit_code == 0, result.output
    return db, json.loads(result.output)


def run(db, *args):
    return runner.invoke(app, ["--db", db, *args])


def test_train_all_trains_each_process_and_learns_every_budget(trained):
    db, summary = trained
    assert [r["selector"] for r in summary["runs"]] == ["binary", "qualitative", "quantitative"]
    assert all(r["trials"] == 4 and r["status"] == "completed" for r in summary["runs"])
    shown = json.loads(run(db, "profiles", "show", "p", "--json").output)
    arms = {(e["process"], e["budget_ms"]) for e in shown}
    # Every budget of every process: binary's 10 ms, qualitative's and quantitative's chains of
    # 1 to max_chain collisions (Figure 8's rates; the default has four links).
    assert arms == {("binary", 10.0), ("qualitative", 20.0), ("qualitative", 30.0), ("qualitative", 40.0),
                    ("qualitative", 50.0), ("quantitative", 40.0), ("quantitative", 70.0), ("quantitative", 100.0),
                    ("quantitative", 130.0)}
    assert all(e["count"] >= 1 and e["q_error_m"] >= 0 for e in shown)


def test_profiles_show_filters(trained):
    db, _ = trained
    rows = json.loads(run(db, "profiles", "show", "p", "--process", "binary", "--feature", "speed=fast", "--json").output)
    assert rows and all(e["process"] == "binary" and "/fast/" in e["label"] for e in rows)
    bad = run(db, "profiles", "show", "p", "--feature", "speed=warp")
    assert bad.exit_code == 2 and "speed is one of" in bad.output


def test_profiles_show_without_a_name_shows_the_default_set_or_the_only_one_and_says_which(trained, tmp_path):
    db, _ = trained
    named = run(db, "profiles", "show", "p", "--json")
    implied = run(db, "profiles", "show", "--json")
    assert implied.exit_code == 0 and json.loads(implied.stdout) == json.loads(named.stdout)
    assert "profile set 'p' (the store's only set)" in implied.stderr
    # A copy of the store with a second set: which one is not guessed, the two are named.
    copy = str(tmp_path / "two.db")
    source, target = sqlite3.connect(db), sqlite3.connect(copy)
    source.backup(target)  # the whole database, whatever its write-ahead log still holds
    source.close()
    target.close()
    exported = tmp_path / "p.json"
    assert run(copy, "profiles", "export", "p", "-o", str(exported)).exit_code == 0
    assert run(copy, "profiles", "import", str(exported), "--name", "q").exit_code == 0
    before = Path(copy).read_bytes()
    two = run(copy, "profiles", "show")
    assert two.exit_code == 2 and two.stdout == ""
    assert two.stderr.strip() == "error: name a profile set: this store has 'p', 'q' (`delibctl profiles list`)"
    assert Path(copy).read_bytes() == before  # nothing written
    # Forgetting what a set learnt is never implied: reset (and export) still need the name.
    for command in ("reset", "export"):
        refused = run(copy, "profiles", command)
        assert refused.exit_code == 2 and "Missing argument 'NAME'" in refused.stderr, command
    assert Path(copy).read_bytes() == before
    # With a set named 'default' (what evaluate and simulate read without --profiles): that one.
    assert run(copy, "profiles", "import", str(exported), "--name", "default").exit_code == 0
    chosen = run(copy, "profiles", "show", "--json")
    assert chosen.exit_code == 0 and json.loads(chosen.stdout) == json.loads(named.stdout)
    assert "profile set 'default' (the set `delibctl train` learns into without --profiles)" in chosen.stderr


def test_evaluate_reads_profiles_without_changing_them(trained):
    db, _ = trained
    before = run(db, "profiles", "export", "p").output
    result = run(db, "evaluate", "--selector", "coordinated", "--profiles", "p", "--runs", "2", "--trials", "3",
                 "--workers", "1", "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert len(data["runs"]) == 2 and data["physics_steps"] > 0
    assert run(db, "profiles", "export", "p").output == before


def test_evaluate_learn_changes_profiles(trained):
    db, _ = trained
    before = run(db, "profiles", "export", "p").output
    result = run(db, "evaluate", "--selector", "quantitative", "--profiles", "p", "--runs", "1", "--trials", "2",
                 "--learn", "--workers", "1", "--json")
    assert result.exit_code == 0, result.output
    assert run(db, "profiles", "export", "p").output != before


def test_export_reset_import_round_trip(trained, tmp_path):
    db, _ = trained
    for fmt in ("json", "csv"):
        out = tmp_path / f"p.{fmt}"
        assert run(db, "profiles", "export", "p", "--format", fmt, "-o", str(out)).exit_code == 0
        exported = out.read_text()
        assert run(db, "profiles", "import", str(out), "--name", f"copy-{fmt}").exit_code == 0
        again = run(db, "profiles", "export", f"copy-{fmt}", "--format", fmt).output
        assert again.replace(f"copy-{fmt}", "p") == exported
    # reset asks first; "no" keeps the set
    kept = runner.invoke(app, ["--db", db, "profiles", "reset", "copy-json"], input="n\n")
    assert kept.exit_code != 0
    assert json.loads(run(db, "profiles", "show", "copy-json", "--json").output)
    assert run(db, "profiles", "reset", "copy-json", "--yes").exit_code == 0
    assert json.loads(run(db, "profiles", "show", "copy-json", "--json").output) == []
    # import into an existing name needs --replace
    refused = run(db, "profiles", "import", str(tmp_path / "p.json"), "--name", "copy-json")
    assert refused.exit_code == 2 and "--replace" in refused.output
    assert run(db, "profiles", "import", str(tmp_path / "p.json"), "--name", "copy-json", "--replace").exit_code == 0


def test_profiles_export_holds_no_timestamps_or_ids(trained):
    db, _ = trained
    text = run(db, "profiles", "export", "p", "--format", "json").output
    data = json.loads(text)
    assert "created_at" not in text and "updated_at" not in text and '"id"' not in text
    assert data


def test_runs_list_and_show(trained):
    db, _ = trained
    runs = json.loads(run(db, "runs", "list", "--json").output)
    assert runs and {"name", "status", "kind", "selector"} <= set(runs[0])
    shown = json.loads(run(db, "runs", "show", runs[0]["name"], "--json").output)
    assert shown["config"]["config"]["experiment"]["seed"] == 3
    missing = run(db, "runs", "show", "no-such-run")
    assert missing.exit_code == 2 and missing.output.startswith("error:")


def test_reading_commands_never_create_a_database(tmp_path):
    db = tmp_path / "none.db"
    for args in (["profiles", "list"], ["runs", "list"], ["profiles", "show", "x"], ["report"]):
        result = run(str(db), *args)
        assert result.exit_code == 2 and "no database" in result.output
    assert not db.exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["train", "--trials", "0"], "--trials"),
        (["train", "--alpha", "0"], "--alpha"),
        (["train", "--alpha", "1.5"], "--alpha"),
        (["train", "--process", "psychic"], "unknown process"),
        (["evaluate", "--selector", "psychic"], "unknown selector"),
        (["evaluate", "--selector", "coordinated", "--profiles", "never-trained"], "no database"),
        (["evaluate", "--selector", "binary", "--budget", "70"], "no 70 ms budget"),
        (["evaluate", "--rule", "deadline"], "--deadline-ms"),
    ],
)
def test_bad_arguments_write_nothing(tmp_path, args, message):
    db = tmp_path / "fresh.db"
    result = run(str(db), *args)
    assert result.exit_code == 2
    assert message in result.output and "Traceback" not in result.output
    assert not db.exists()


def test_not_a_database(tmp_path):
    bogus = tmp_path / "notes.db"
    bogus.write_text("hello, I am not SQLite\n")
    result = run(str(bogus), "profiles", "list")
    assert result.exit_code == 2 and "not a delibctl database" in result.output
    assert bogus.read_text() == "hello, I am not SQLite\n"


def test_evaluate_unknown_profile_set_in_existing_store(trained):
    db, _ = trained
    result = run(db, "evaluate", "--selector", "coordinated", "--profiles", "never-trained", "--runs", "1", "--trials", "1")
    assert result.exit_code == 2 and "no profile set named 'never-trained'" in result.output


def test_runs_list_filters_by_study_kind_and_status(tmp_path):
    """--study takes a batch or a study (the rows recorded as its parts: a batch named as if it
    were one, ``s_1:exp2:binary`` beside a train batch ``s_1``, is not; nor LIKE wildcards);
    --kind and --status narrow it; bad values are one line."""
    db = str(tmp_path / "f.db")
    for args in (["train", "--process", "binary", "--trials", "2", "--profiles", "p", "--name", "s_1"],
                 ["evaluate", "--selector", "binary", "--runs", "2", "--trials", "2", "--name", "s_1:exp2:binary"],
                 ["evaluate", "--selector", "binary", "--runs", "1", "--trials", "2", "--name", "s_10"],
                 ["evaluate", "--selector", "binary", "--runs", "1", "--trials", "2", "--name", "sx1:e"]):
        assert run(db, *args, "--workers", "1").exit_code == 0

    def names(*args):
        result = run(db, "runs", "list", "--json", *args)
        assert result.exit_code == 0, result.output
        return [r["name"] for r in json.loads(result.output)]

    assert names("--study", "s_1") == ["s_1"]  # names are labels (issue 27): nothing made it s_1's part
    assert names("--study", "s_1:exp2:binary") == ["s_1:exp2:binary/01-binary", "s_1:exp2:binary/02-binary"]
    assert names("--study", "s_1", "--kind", "train") == ["s_1"]
    assert names("--kind", "evaluate", "--status", "completed") == [
        "s_1:exp2:binary/01-binary", "s_1:exp2:binary/02-binary", "s_10", "sx1:e"]
    assert names("--status", "running") == []
    assert names("--study", "s_10", "--kind", "train") == []  # the batch exists: an empty list
    table = run(db, "runs", "list", "--study", "s_10")
    assert table.exit_code == 0 and "s_10" in table.output and "s_1:exp2" not in table.output
    for args, message in ((["--study", "s_"], "no batch or study named 's_'"),
                          (["--kind", "simulate"], "--kind: unknown kind 'simulate'"),
                          (["--status", "done"], "--status: unknown status 'done'")):
        bad = run(db, "runs", "list", *args)
        assert bad.exit_code == 2 and bad.output.strip().splitlines() == [bad.output.strip()]
        assert message in bad.output


def test_db_fingerprint_matches_equal_stores_and_tells_different_ones(tmp_path):
    """Two stores built by the same commands hold the same results (whatever the workers):
    equal digests; one more trial changes the trials, samples and runs digests, not the others."""
    dbs = [str(tmp_path / f"{k}.db") for k in ("a", "b", "c")]
    for db, workers, trials in ((dbs[0], "1", "3"), (dbs[1], "2", "3"), (dbs[2], "1", "4")):
        done = run(db, "evaluate", "--selector", "quantitative", "--runs", "1", "--trials", trials, "--name", "e",
                   "--workers", workers)
        assert done.exit_code == 0, done.output
    prints = []
    for db in dbs:
        result = run(db, "db", "fingerprint", "--json")
        assert result.exit_code == 0, result.output
        prints.append(json.loads(result.output))
    assert prints[0] == prints[1]
    assert prints[0]["tables"]["trials"]["rows"] == 3 and prints[2]["tables"]["trials"]["rows"] == 4
    changed = {t for t in prints[0]["tables"] if prints[0]["tables"][t] != prints[2]["tables"][t]}
    assert changed == {"trials", "samples", "runs"} and prints[0]["sha256"] != prints[2]["sha256"]
    text = run(dbs[0], "db", "fingerprint")
    assert text.exit_code == 0 and prints[0]["sha256"] in text.output
    missing = run(str(tmp_path / "none.db"), "db", "fingerprint")
    assert missing.exit_code == 2 and missing.output.startswith("error: no database at")


def test_a_command_closes_its_store_when_it_ends(tmp_path):
    """Every command's store is closed as it ends (store_access.open_store), not when its engine
    happens to be collected: SQLite then checkpoints and removes the WAL file at once."""
    import gc

    db = tmp_path / "s.db"
    gc.disable()  # a collection would close a forgotten engine too, and hide the omission
    try:
        for args in (["train", "--process", "binary", "--trials", "1", "--workers", "1"], ["runs", "list"],
                     ["profiles", "show", "default", "--json"], ["studies", "list"]):
            result = runner.invoke(app, ["--db", str(db), *args])
            assert result.exit_code == 0, result.output
            assert sorted(p.name for p in tmp_path.iterdir()) == ["s.db"], args
    finally:
        gc.enable()
