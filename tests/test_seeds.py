"""The "seeds" study kind (issue 27's proof that a kind is its own modules and one registry
line): a stored study's config re-run at chosen seeds, each seed's study the very study
``reproduce --seed S`` of that config is, reported with a test across seeds."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from support import TINY_STUDY, cli, ok

from delibctl.experiments.seeds import across_seeds, parse_seeds
from delibctl.experiments.summary import study_summary
from delibctl.store import Store


@pytest.fixture(scope="module")
def stores(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A store with a tiny study (seed 1) and a seeds study of it at 7 and 8; another store
    with the same config reproduced at seed 7 on its own."""
    root = tmp_path_factory.mktemp("seeds")
    config = root / "tiny.toml"
    config.write_text(TINY_STUDY, encoding="utf-8")
    main, alone = root / "main.db", root / "alone.db"
    ok(cli(main, "reproduce", "--config", str(config), "--name", "base", "--workers", "1"))
    ok(cli(main, "seeds", "held", "--study", "base", "--seeds", "7,8", "--workers", "1"))
    ok(cli(alone, "reproduce", "--config", str(config), "--seed", "7", "--name", "solo", "--workers", "1"))
    return main, alone


def test_a_seeds_member_plays_what_reproduce_at_that_seed_plays(stores: tuple[Path, Path]) -> None:
    main, alone = stores
    with Store.open(f"sqlite:///{main}", create=False) as a, Store.open(f"sqlite:///{alone}", create=False) as b:
        for part in (":exp2:coordinated", ":exp2:random", ":exp2:qualitative@20ms"):
            assert a.trial_rows("held-s7" + part) == b.trial_rows("solo" + part), part
        assert a.train_samples("held-s7:exp1") == b.train_samples("solo:exp1")
        assert a.trial_rows("held-s7:exp2:coordinated") != a.trial_rows("held-s8:exp2:coordinated")


def test_the_seeds_study_owns_its_members_and_lists_as_one_line(stores: tuple[Path, Path]) -> None:
    main, _ = stores
    listed = json.loads(ok(cli(main, "studies", "list", "--json")).stdout)
    assert [(s["name"], s["kind"]) for s in listed] == [("base", "study"), ("held", "seeds")]
    assert listed[1]["contents"] == "'base' at 2 seeds (7, 8)" and listed[1]["status"] == "completed"
    with Store.open(f"sqlite:///{main}", create=False) as store:
        assert [(i.name, i.kind) for i in store.list_studies(parent="held")] == [("held-s7", "study"), ("held-s8", "study")]
        assert {i.parent for i in store.list_studies(kind="train")} == {"base", "held-s7", "held-s8"}
    runs = {r["name"].split(":")[0] for r in json.loads(ok(cli(main, "runs", "list", "--study", "held", "--json")).stdout)}
    assert runs == {"held-s7", "held-s8"}  # its parts' parts: each member's batches, by parent, not by name
    refused = cli(main, "report", "--study", "held-s7:exp1")
    assert refused.exit_code != 0 and "is part of the study 'held-s7'" in refused.output


def test_the_summary_is_each_members_own_and_the_report_says_so(stores: tuple[Path, Path], tmp_path: Path) -> None:
    main, _ = stores
    summary = json.loads(ok(cli(main, "report", "--study", "held", "--json", "--out", str(tmp_path / "r"))).stdout)
    assert summary["kind"] == "seeds" and summary["of"] == "base"
    # Each member's own summary: what `report --study MEMBER --json` prints (build_report's),
    # read without drawing the member's figures again.
    with Store.open(f"sqlite:///{main}", create=False) as store:
        for row in summary["seeds"]:
            own = study_summary(store, row["study"])
            assert row["coordinated_pct"] == own["experiment2"]["coordinated"]["interceptions_pct"]["mean"]
            assert row["sbs"] == own["virtual_best"]["sbs"]
    assert [a["verdict"] for a in summary["across"]] == ["too few runs (2)", "too few runs (2)"]
    text = (tmp_path / "r" / "report.md").read_text(encoding="utf-8")
    assert "# delibctl seeds study `held`" in text and "| 7 | held-s7 |" in text


def test_bad_seeds_are_one_line_and_write_nothing(stores: tuple[Path, Path]) -> None:
    main, _ = stores
    before = main.read_bytes()
    for args, said in ((["--study", "base", "--seeds", "7,7"], "--seeds: seed 7 given more than once"),
                       (["--study", "base", "--seeds", "x"], "--seeds: 'x' is not a seed"),
                       (["--study", "nope", "--seeds", "9"], "--study: no study or group named 'nope'"),
                       (["--seeds", "9"], "--study: name the study"),
                       (["--study", "base", "--seeds", "7"], "seeds study 'held' exists: pass --resume"),
                       (["--study", "base", "--seeds", "7"], "'base' is stored already and is not a seeds study")):
        name = "held" if "'held'" in said else "base" if "'base' is" in said else "other"
        out = cli(main, "seeds", name, *args)
        lines = out.output.strip().splitlines()
        assert out.exit_code != 0 and len(lines) == 1 and said in lines[0], (args, out.output)
    assert main.read_bytes() == before


def test_seed_lists_and_the_test_across_seeds() -> None:
    assert parse_seeds("7,8,9") == (7, 8, 9) and parse_seeds("1,5-7") == (1, 5, 6, 7)
    for bad in ("", "3,-1", "2-1x"):
        with pytest.raises(ValueError, match="--seeds"):
            parse_seeds(bad)
    # Five seeds where the coordinator is always 2 points ahead, give or take: it holds; the
    # same values the other way round fail; two seeds are too few to say.
    c, b = [70.0, 71.0, 69.5, 72.0, 70.5], [68.0, 69.2, 67.4, 70.1, 68.3]
    assert across_seeds("c beats b", c, b)["verdict"] == "holds"
    assert across_seeds("b beats c", b, c)["verdict"] == "fails"
    two = across_seeds("c beats b", c[:2], b[:2])
    assert two["verdict"] == "too few runs (2)" and two["seeds"] == 2
    assert math.isclose(across_seeds("c", c, b)["difference_pct"]["mean"], sum(c) / 5 - sum(b) / 5)


def test_the_api_gives_a_seeds_study_s_printed_tables(stores: tuple[Path, Path]) -> None:
    from delibctl import api

    store = api.open_store(stores[0])
    try:
        per_seed = api.summary(store, "held")
        across = api.summary(store, "held", "across seeds")
    finally:
        store.close()
    assert [(r["seed"], r["study"]) for r in per_seed] == [("7", "held-s7"), ("8", "held-s8")]
    assert across and all(r["verdict"] and r["seeds"] == "2" for r in across)
