"""Every CSV delibctl writes is plain CSV that other tools read as it is: a header, then rows,
every float back bit for bit (``profiles export --format csv``, ``simulate --trajectory`` and
``--events``); what a table cannot hold (a profile set's name) is in a JSON sidecar beside it."""

from __future__ import annotations

import csv
import io
import json
import math
import struct
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from delibctl.cli.app import app
from delibctl.coordination.profiles import ProcessProfile, ProfileTable
from delibctl.store import Store
from delibctl.cli.profile_files import COLUMNS, profiles_from_text, profiles_to_csv

runner = CliRunner()
AWKWARD = ["semi;colon,comma", 'say "hi"', "it's", "Δ-ü 名前 🙂", "two  spaces", "tab\there", "line\nbreak", "#hash"]


def invoke(*args: str) -> object:
    return runner.invoke(app, list(args))


def bits(x: float) -> int:
    return int(struct.unpack("<q", struct.pack("<d", x))[0])


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    db = tmp_path_factory.mktemp("csv") / "t.db"
    result = runner.invoke(app, ["--db", str(db), "train", "--process", "all", "--trials", "2", "--profiles", "p",
                                 "--workers", "1", "--json"])
    assert result.exit_code == 0, result.output
    return db


def stored(db: Path, name: str) -> ProfileTable:
    with Store.open(f"sqlite:///{db}", create=False) as store:
        return store.load_profiles(name)


def test_profiles_csv_is_a_header_then_rows_and_the_name_is_in_its_sidecar(trained: Path, tmp_path: Path) -> None:
    out = tmp_path / "p.csv"
    result = runner.invoke(app, ["--db", str(trained), "profiles", "export", "p", "--format", "csv", "-o", str(out)])
    assert result.exit_code == 0, result.output
    text = out.read_text(encoding="utf-8")
    assert text.splitlines()[0] == ",".join(COLUMNS) and "#" not in text
    rows = list(csv.DictReader(io.StringIO(text)))
    table = stored(trained, "p")
    assert len(rows) == len(table) > 0
    for row, ((c, d, t), p) in zip(rows, table):
        assert (int(row["problem_class"]), row["process"], int(row["count"])) == (c, d, p.count)
        assert bits(float(row["budget_ms"])) == bits(t) and bits(float(row["q"])) == bits(p.q)
    meta = json.loads((tmp_path / "p.csv.json").read_text(encoding="utf-8"))
    assert meta["format"] == "delibctl-profiles-csv/1" and meta["name"] == "p" and meta["rows"] == len(table)
    # The same CSV on standard output (nowhere for the name: import it with --name).
    shown = runner.invoke(app, ["--db", str(trained), "profiles", "export", "p", "--format", "csv"])
    assert shown.stdout == text


def test_a_csv_imports_by_its_sidecar_or_with_name(trained: Path, tmp_path: Path) -> None:
    out = tmp_path / "p.csv"
    assert invoke("--db", str(trained), "profiles", "export", "p", "--format", "csv", "-o", str(out)).exit_code == 0
    other = str(tmp_path / "other.db")
    imported = runner.invoke(app, ["--db", other, "profiles", "import", str(out)])
    assert imported.exit_code == 0 and "into profile set 'p'" in imported.stdout, imported.output
    assert stored(Path(other), "p") == stored(trained, "p")
    (tmp_path / "p.csv.json").unlink()
    bare = runner.invoke(app, ["--db", other, "profiles", "import", str(out), "--replace"])
    assert bare.exit_code == 2 and bare.stderr.strip() == (
        f"error: {out}: names no profile set and has no sidecar {out}.json: pass --name")
    named = runner.invoke(app, ["--db", other, "profiles", "import", str(out), "--name", "q"])
    assert named.exit_code == 0 and stored(Path(other), "q") == stored(trained, "p")


def test_a_sidecar_left_from_another_export_is_not_taken_for_this_one(trained: Path, tmp_path: Path) -> None:
    """A CSV changed after its export (another export redirected over it, an edit) keeps the old
    sidecar beside it: the digest tells, and the name is not taken from it."""
    out = tmp_path / "p.csv"
    assert invoke("--db", str(trained), "profiles", "export", "p", "--format", "csv", "-o", str(out)).exit_code == 0
    with out.open("a", encoding="utf-8") as fh:
        fh.write("71,binary,999.0,0.5,1\n")
    result = runner.invoke(app, ["--db", str(tmp_path / "o.db"), "profiles", "import", str(out)])
    assert result.exit_code == 2 and "was written for another version of the CSV" in result.stderr
    assert not (tmp_path / "o.db").exists()


@pytest.mark.parametrize("name", AWKWARD[:5])
def test_awkward_set_names_survive_a_csv_export(tmp_path: Path, name: str) -> None:
    db, out = tmp_path / "n.db", tmp_path / "n.csv"
    table = ProfileTable({(3, "binary", 10.0): ProcessProfile(0.1 + 0.2, 7)})
    with Store.open(f"sqlite:///{db}", create=True) as store:
        store.replace_profiles(name, table)
    assert invoke("--db", str(db), "profiles", "export", "--format", "csv", "-o", str(out), "--", name).exit_code == 0
    assert json.loads((tmp_path / "n.csv.json").read_text(encoding="utf-8"))["name"] == name
    other = tmp_path / "o.db"
    assert invoke("--db", str(other), "profiles", "import", str(out)).exit_code == 0
    with Store.open(f"sqlite:///{other}", create=False) as store:
        assert [n for n, *_ in store.profile_set_names()] == [name] and store.load_profiles(name) == table


finite = st.floats(allow_nan=False, allow_infinity=False)


@settings(max_examples=100, deadline=None)
@given(entries=st.dictionaries(
    st.tuples(st.integers(0, 71), st.sampled_from(["binary", *AWKWARD]), finite.filter(lambda b: b >= 0).map(abs)),
    st.tuples(finite, st.integers(0, 2**62)), max_size=10))
def test_csv_module_reads_any_table_losslessly(entries: dict) -> None:  # type: ignore[type-arg]
    """Any finite floats, any text in a column (commas, quotes, unicode, line breaks)."""
    table = ProfileTable({k: ProcessProfile(q, n) for k, (q, n) in entries.items()})
    rows = list(csv.reader(io.StringIO(profiles_to_csv(table), newline="")))
    assert rows[0] == list(COLUMNS)
    assert [(int(c), d, bits(float(t)), bits(float(q)), int(n)) for c, d, t, q, n in rows[1:]] == [
        (c, d, bits(t), bits(p.q), p.count) for (c, d, t), p in table]


def test_pandas_reads_the_csvs_losslessly(trained: Path, tmp_path: Path) -> None:
    pd = pytest.importorskip("pandas", reason="pandas is in the test extra; this environment lacks it")
    table = ProfileTable({(k, d, float(10 * k)): ProcessProfile(math.pi / (k + 1) * 10 ** (k - 4), k)
                          for k, d in enumerate(["binary", *AWKWARD])} | dict(stored(trained, "p")))
    frame = pd.read_csv(io.StringIO(profiles_to_csv(table)), dtype={"process": str}, keep_default_na=False)
    assert list(frame.columns) == list(COLUMNS) and len(frame) == len(table)
    for row, ((c, d, t), p) in zip(frame.itertuples(index=False), table):
        assert (row.problem_class, row.process, row.count) == (c, d, p.count)
        assert bits(row.budget_ms) == bits(t) and bits(row.q) == bits(p.q)
    out = tmp_path / "p.csv"
    assert invoke("--db", str(trained), "profiles", "export", "p", "--format", "csv", "-o", str(out)).exit_code == 0
    frame = pd.read_csv(out)  # as exported, no options
    assert list(frame.columns) == list(COLUMNS) and len(frame) == len(stored(trained, "p"))
    assert profiles_from_text(out.read_text(encoding="utf-8"))[1] == stored(trained, "p")


def test_simulate_csvs_hold_the_trial_exactly(tmp_path: Path) -> None:
    """--trajectory and --events: a header, then rows; every number is the simulator's."""
    from delibctl.config import DEFAULT
    from delibctl.coordination.selectors import FixedSelector
    from delibctl.deliberation import build_processes
    from delibctl.trial import run_trial

    traj, events = tmp_path / "t.csv", tmp_path / "e.csv"
    result = runner.invoke(app, ["simulate", "--seed", "2", "--process", "binary", "--trajectory", str(traj),
                                 "--events", str(events)])
    assert result.exit_code == 0, result.output
    processes = build_processes(DEFAULT)
    trial = run_trial(DEFAULT, 2, FixedSelector("binary", 10.0), processes, record_trajectory=True)
    rows = list(csv.reader(traj.open(newline="", encoding="utf-8")))
    assert rows[0][:3] == ["t", "ball_x", "ball_y"] and len(rows) == len(trial.trajectory) + 1
    assert [[bits(float(v)) for v in r] for r in rows[1:]] == [[bits(float(v)) for v in r] for r in trial.trajectory]
    hits = list(csv.DictReader(events.open(newline="", encoding="utf-8")))
    assert [h["hit"] for h in hits] == [e.kind for e in trial.events] and hits
    assert [bits(float(h["vx_after"])) for h in hits] == [bits(e.velocity_after[0]) for e in trial.events]
    pd = pytest.importorskip("pandas", reason="pandas is in the test extra; this environment lacks it")
    frame = pd.read_csv(traj)
    assert len(frame) == len(trial.trajectory)
    assert [bits(x) for x in frame["ball_x"]] == [bits(float(r[1])) for r in trial.trajectory]
    assert list(pd.read_csv(events)["hit"]) == [e.kind for e in trial.events]
