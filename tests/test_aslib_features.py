"""Issue 29: `aslib export --features raw|both` gives the percept's raw measurements (stored
since revision 0010) as ASlib features, which `aslib evaluate` reads back."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

arff = pytest.importorskip("arff")
pytest.importorskip("yaml")

from support import cli, ok, rows  # noqa: E402

from delibctl.config import DEFAULT  # noqa: E402

RAW = [f"{n}_raw" for n in DEFAULT.perception.features]


@pytest.fixture(scope="module")
def batch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    db = tmp_path_factory.mktemp("aslibf") / "s.db"
    ok(cli(db, "train", "--trials", "3", "--profiles", "p", "--workers", "1"))
    ok(cli(db, "evaluate", "--selector", "coordinated", "--profiles", "p", "--runs", "2", "--trials", "3",
           "--score-all-arms", "--name", "all", "--workers", "1"))
    return db


def _values(sc: Path) -> dict:  # type: ignore[type-arg]
    return arff.loads((sc / "feature_values.arff").read_text(encoding="utf-8"))


def test_raw_features_are_the_stored_measurements_of_each_cycle(batch: Path, tmp_path: Path) -> None:
    sc = tmp_path / "raw"
    ok(cli(batch, "aslib", "export", "all", str(sc), "--features", "raw"))
    data = _values(sc)
    assert [n for n, _ in data["attributes"]][2:] == RAW
    stored = {}
    for run_index, trial, cycle, text in rows(batch, "SELECT r.run_index, t.trial_index, s.cycle, s.features_json "
                                                     "FROM samples s JOIN trials t ON t.id = s.trial_id "
                                                     "JOIN runs r ON r.id = t.run_id WHERE r.name LIKE 'all%'"):
        stored[f"run{run_index}-t{trial}-c{cycle}"] = [1e6 if v == math.inf else v for v in json.loads(text)]
    assert sorted(r[0] for r in data["data"]) == sorted(stored)
    for row in data["data"]:
        assert row[2:] == pytest.approx(stored[row[0]], rel=1e-12)
    # Read back as any scenario, its features the raw ones (what `aslib evaluate` learns from).
    from delibctl.aslib.scenario import read_scenario

    scenario = read_scenario(sc)
    assert scenario.features == tuple(RAW) and scenario.feature_values.shape == (len(stored), len(RAW))
    assert scenario.step_provides.get("classify", tuple(RAW)) == tuple(RAW)


def test_both_gives_the_bins_then_the_raw_features_and_a_bad_choice_is_one_line(batch: Path, tmp_path: Path) -> None:
    sc = tmp_path / "both"
    ok(cli(batch, "aslib", "export", "all", str(sc), "--features", "both"))
    names = [n for n, _ in _values(sc)["attributes"]][2:]
    assert names == [*DEFAULT.perception.features, *RAW]
    assert "_raw" in (sc / "readme.txt").read_text()
    bad = cli(batch, "aslib", "export", "all", str(tmp_path / "x"), "--features", "pixels")
    assert bad.exit_code == 2 and "--features: one of bins, raw, both" in bad.output
    assert not (tmp_path / "x").exists()


def test_a_batch_stored_before_revision_0010_exports_its_raw_features_as_missing(batch: Path, tmp_path: Path) -> None:
    import sqlite3

    from sqlalchemy import create_engine, text

    old = tmp_path / "old.db"
    with sqlite3.connect(batch) as src, sqlite3.connect(old) as dst:  # the WAL's pages too
        src.backup(dst)
    engine = create_engine(f"sqlite:///{old}")
    with engine.begin() as conn:
        conn.execute(text("UPDATE samples SET features_json = NULL"))
    engine.dispose()
    sc = tmp_path / "old"
    ok(cli(old, "aslib", "export", "all", str(sc), "--features", "both"))
    data = _values(sc)
    assert all(v is None for row in data["data"] for v in row[2 + len(RAW):])  # '?': not recorded
    assert all(v is not None for row in data["data"] for v in row[2: 2 + len(RAW)])  # the bins are there
