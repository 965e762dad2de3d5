"""Profiles carry their provenance (issue 12): the class layout, knowledge and alpha they were
learnt under; a different layout is refused for any use, other knowledge or alpha for learning."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest
from support import cli, ok

from delibctl.config import DEFAULT
from delibctl.coordination.provenance import Provenance, difference
from delibctl.perception import PAPER_LAYOUT, layout_of

DEFAULT_LAYOUT = layout_of(DEFAULT.perception, DEFAULT.world)  # what a set learnt under the defaults records

PAPER = Provenance.of(PAPER_LAYOUT.describe(), "k" * 64, 0.3)


def config(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def counts(db: Path) -> tuple[int, ...]:
    con = sqlite3.connect(db)
    try:
        return tuple(con.execute(f"SELECT count(*) FROM {t}").fetchone()[0]
                     for t in ("studies", "runs", "trials", "samples", "profiles", "profile_sets"))
    finally:
        con.close()


# -- the comparison ----------------------------------------------------------------------------


def test_a_layout_difference_is_named_by_feature_and_setting() -> None:
    speed = DEFAULT.perception.__class__(features=PAPER_LAYOUT.names, speed_edges=(2.5, 5.0))
    other = Provenance.of(layout_of(speed, DEFAULT.world).describe(), PAPER.knowledge, PAPER.alpha)
    assert difference(PAPER, other, learning=False) == (
        "learnt under another class layout: feature 'speed': edges_m_per_s [2.0, 5.0] there, [2.5, 5.0] here")
    fewer = DEFAULT.perception.__class__(features=("distance", "speed"))
    assert difference(PAPER, Provenance.of(layout_of(fewer, DEFAULT.world).describe(), None, None),
                      learning=False) == ("learnt under another class layout: features distance, speed, wall, "
                                          "object, direction there, distance, speed here")


def test_knowledge_and_alpha_matter_only_to_learning_and_unrecorded_fields_are_accepted() -> None:
    other = Provenance(PAPER.layout, "j" * 64, 0.1)
    assert difference(PAPER, other, learning=False) is None
    assert "other predictor knowledge (kkkkkkkkkkkk there, jjjjjjjjjjjj here" in difference(PAPER, other, learning=True)
    assert difference(PAPER, Provenance(PAPER.layout, PAPER.knowledge, 0.1), learning=True) == (
        "learnt with learning.alpha = 0.3 (here 0.1)")
    assert difference(Provenance(), other, learning=True) is None  # imported without provenance
    assert PAPER.filled(Provenance()) == PAPER and Provenance().filled(PAPER) == PAPER


def test_the_paper_layout_is_the_72_classes_delibctl_always_stored() -> None:
    assert PAPER_LAYOUT.count == 72 and PAPER_LAYOUT.names == ("distance", "speed", "wall", "object", "direction")
    for index in range(72):
        assert PAPER_LAYOUT.index(PAPER_LAYOUT.bins(index)) == index
    # The mixed radix of revision 0001's ProblemClass.index: distance most significant.
    assert PAPER_LAYOUT.index((1, 2, 0, 1, 1)) == (((1 * 3 + 2) * 2 + 0) * 2 + 1) * 2 + 1


# -- through the CLI -----------------------------------------------------------------------------


@pytest.fixture
def trained(tmp_path: Path) -> Path:
    db = tmp_path / "p.db"
    ok(cli(db, "train", "--process", "binary", "--trials", "2", "--profiles", "p", "--workers", "1", "--json"))
    return db


def test_a_set_records_what_it_was_learnt_under(trained: Path) -> None:
    from delibctl.store import open_store, resolve_url

    with open_store(resolve_url(str(trained)), create=False) as store:
        got = store.profile_provenance("p")
    assert got.layout == tuple(DEFAULT_LAYOUT.describe()) and got.alpha == DEFAULT.learning.alpha
    assert got.knowledge is not None and len(got.knowledge) == 64


def test_another_layout_is_refused_for_training_and_evaluating_and_nothing_is_written(trained: Path,
                                                                                     tmp_path: Path) -> None:
    bins = config(tmp_path, "bins.toml", "[perception]\nspeed_edges = [2.5, 5.0]\n")
    before = counts(trained)
    expected = ("error: profile set 'p' was learnt under another class layout: feature 'speed': edges_m_per_s "
                "[2.0, 5.0] there, [2.5, 5.0] here: use another set (--profiles NAME) or the settings it was learnt "
                "under")
    for args in (["train", "--process", "binary", "--trials", "1", "--profiles", "p", "--name", "t2"],
                 ["evaluate", "--selector", "coordinated", "--profiles", "p", "--runs", "1", "--trials", "1",
                  "--name", "e2"],
                 ["simulate", "--selector", "coordinated", "--profiles", "p", "--seed", "1"]):
        refused = cli(trained, *args, "--workers", "1", "--config", bins) if args[0] != "simulate" else \
            cli(trained, *args, "--config", bins)
        assert refused.exit_code == 2, refused.output
        lines = refused.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in refused.output
        assert lines[0] == (expected if args[0] != "simulate" else
                            expected.replace("error: profile set", "error: --profiles: profile set")
                            .removesuffix(": use another set (--profiles NAME) or the settings it was learnt under"))
        assert counts(trained) == before  # nothing written


def test_another_alpha_or_knowledge_is_refused_for_learning_only(trained: Path, tmp_path: Path) -> None:
    alpha = config(tmp_path, "alpha.toml", "[learning]\nalpha = 0.3\n")
    refused = cli(trained, "train", "--process", "binary", "--trials", "1", "--profiles", "p", "--name", "t2",
                  "--workers", "1", "--config", alpha)
    assert refused.exit_code == 2 and f"learnt with learning.alpha = {DEFAULT.learning.alpha:g} (here 0.3)" in refused.stderr
    ok(cli(trained, "evaluate", "--selector", "coordinated", "--profiles", "p", "--runs", "1", "--trials", "1",
           "--workers", "1", "--config", alpha, "--json"))  # selecting reads Q, not how it was averaged
    knowledge = config(tmp_path, "knowledge.toml", "[knowledge]\nseed = 777\n")
    refused = cli(trained, "train", "--process", "binary", "--trials", "1", "--profiles", "p", "--name", "t3",
                  "--workers", "1", "--config", knowledge)
    assert refused.exit_code == 2 and "learnt with other predictor knowledge" in refused.stderr


def test_export_and_import_carry_the_provenance(trained: Path, tmp_path: Path) -> None:
    out = tmp_path / "p.json"
    ok(cli(trained, "profiles", "export", "p", "-o", str(out)))
    assert json.loads(out.read_text())["provenance"]["class_layout"] == DEFAULT_LAYOUT.describe()
    csv_out = tmp_path / "p.csv"
    ok(cli(trained, "profiles", "export", "p", "--format", "csv", "-o", str(csv_out)))
    bins = config(tmp_path, "bins.toml", "[perception]\ndistance_edges = [0.5, 2.0]\n")
    for i, file in enumerate((out, csv_out)):
        other = tmp_path / f"other{i}.db"
        ok(cli(other, "profiles", "import", str(file)))
        refused = cli(other, "evaluate", "--selector", "coordinated", "--profiles", "p", "--runs", "1", "--trials",
                      "1", "--workers", "1", "--config", bins)
        assert refused.exit_code == 2 and "feature 'distance': edges_m [1.0, 2.0] there, [0.5, 2.0] here" in refused.stderr


def test_a_file_without_provenance_imports_unrecorded_and_the_first_learner_records_it(trained: Path,
                                                                                        tmp_path: Path) -> None:
    out = tmp_path / "p.json"
    ok(cli(trained, "profiles", "export", "p", "-o", str(out)))
    data = json.loads(out.read_text())
    del data["provenance"]  # as delibctl wrote it before issue 12
    out.write_text(json.dumps(data))
    other = tmp_path / "o.db"
    ok(cli(other, "profiles", "import", str(out)))
    bins = config(tmp_path, "bins.toml", "[perception]\ndistance_edges = [0.5, 2.0]\n")
    ok(cli(other, "train", "--process", "binary", "--trials", "1", "--profiles", "p", "--workers", "1", "--config",
           bins, "--json"))  # not recorded: accepted, and now recorded
    refused = cli(other, "train", "--process", "binary", "--trials", "1", "--profiles", "p", "--name", "again",
                  "--workers", "1", "--json")
    assert refused.exit_code == 2 and "edges_m [0.5, 2.0] there, [1.0, 2.0] here" in refused.stderr


def test_an_unknown_feature_in_a_config_is_a_one_line_error(tmp_path: Path) -> None:
    bad = config(tmp_path, "bad.toml", '[perception]\nfeatures = ["distance", "colour"]\n')
    result = cli(tmp_path / "x.db", "train", "--process", "binary", "--trials", "1", "--config", bad)
    assert result.exit_code == 2
    assert "perception.features: unknown feature 'colour' (choose from distance, speed, wall, object, direction" \
        in result.stderr
    assert not (tmp_path / "x.db").exists()
