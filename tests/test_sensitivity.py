"""delibctl sensitivity (issue 14, item 4): degraded profiles, the coordinator on the same
scenes at every level, the report, resuming and bad input."""

from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from figure_checks import assert_nothing_clipped
from PIL import Image
from support import cli, rows, run_ok

from delibctl.coordination.profiles import ProcessProfile, ProfileTable
from delibctl.experiments.degrade import degrade, removed_count, with_missing, with_noise
from delibctl.experiments.sensitivity import SensitivityError, degraded, find_sensitivity, parse_levels
from delibctl.report.figures import DPI, FIGSIZE
from delibctl.seeding import degradation_rng
from delibctl.store import open_store, resolve_url
from delibctl.store.check import check_database

REPORT_PIXELS = (int(FIGSIZE[0] * DPI), int(FIGSIZE[1] * DPI))  # every report figure's size

NAME = "sensitivity-p-s1"
ARGS = ("sensitivity", "--profiles", "p", "--noise", "0,0.5", "--missing", "0.5", "--runs", "2", "--trials", "2")
LEVELS = ("baseline", "noise=0.5", "missing=0.5")


def table(n: int = 40, q: float = 0.3) -> ProfileTable:
    return ProfileTable({(c, d, t): ProcessProfile(q + 0.01 * c, c + 1)
                         for c in range(n // 4) for d, t in (("binary", 10.0), ("quantitative", 50.0),
                                                            ("quantitative", 100.0), ("qualitative", 20.0))})


# --------------------------------------------------------------------------- degradation

def test_noise_zero_is_the_identity_and_noise_moves_every_q() -> None:
    t = table()
    same = with_noise(t, 0.0, degradation_rng(1, 0, 0.0))
    assert same == t and same is not t
    noisy = with_noise(t, 0.05, degradation_rng(1, 0, 0.05))
    assert [k for k, _ in noisy] == [k for k, _ in t]  # the same entries, counts kept
    assert all(a.count == b.count and a.q != b.q for (_, a), (_, b) in zip(noisy, t))


def test_noise_is_clipped_at_zero() -> None:
    t = table(q=0.01)
    noisy = with_noise(t, 2.0, degradation_rng(3, 0, 2.0))
    qs = np.array([p.q for _, p in noisy])
    assert (qs >= 0).all()
    assert (qs == 0).sum() >= len(qs) // 4  # half the draws are below -q: clipped, not negative
    assert (qs > 0.5).any()


@pytest.mark.parametrize("fraction", [0.0, 0.1, 0.25, 0.5, 0.75, 1.0])
def test_removal_removes_exactly_round_f_n_entries_and_keeps_the_rest(fraction: float) -> None:
    t = table(40)
    thinned = with_missing(t, fraction, degradation_rng(1, 1, fraction))
    assert len(t) - len(thinned) == removed_count(fraction, len(t)) == int(fraction * len(t) + 0.5)
    kept = dict(thinned)
    assert all(t.get(k) == p for k, p in kept.items())
    # The pooled fallback is what the remaining class entries say.
    arm = ("quantitative", 50.0)
    left = [p for (c, d, b), p in kept.items() if (d, b) == arm]
    expected = sum(p.q * p.count for p in left) / sum(p.count for p in left) if left else None
    assert (thinned.pooled(arm).q if left else None) == pytest.approx(expected)


def test_removed_count_rounds_half_up() -> None:
    assert [removed_count(0.5, n) for n in (1, 3, 5)] == [1, 2, 3]
    assert removed_count(0.25, 10) == 3 and removed_count(0.0, 7) == 0 and removed_count(1.0, 7) == 7
    with pytest.raises(ValueError):
        removed_count(1.5, 3)


def test_degradations_are_deterministic_per_seed_and_level() -> None:
    t = table()
    for axis, index, level in (("noise", 0, 0.1), ("missing", 1, 0.5)):
        first = degrade(t, axis, level, degradation_rng(1, index, level))
        assert first == degrade(t, axis, level, degradation_rng(1, index, level))
        assert first != degrade(t, axis, level, degradation_rng(2, index, level))
    assert degradation_rng(1, 0, 0.1).random() != degradation_rng(1, 0, 0.1000001).random()


def test_levels_are_parsed_and_bad_levels_are_named() -> None:
    assert parse_levels("--noise", "0, 0.05,0.1", fraction=False) == (0.0, 0.05, 0.1)
    for text, fraction, said in (("a", False, "not a number"), ("-0.1", False, ">= 0"), ("1.5", True, r"\[0, 1\]"),
                                 ("0.1,0.1", False, "given twice"), ("", False, "expected"), ("0,", True, "expected"),
                                 ("nan", False, "finite"), ("inf", False, "finite")):
        with pytest.raises(SensitivityError, match=said):
            parse_levels("--noise", text, fraction=fraction)


# --------------------------------------------------------------------------- end to end

@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    db = tmp_path_factory.mktemp("sensitivity") / "s.db"
    run_ok(db, "train", "--trials", "3", "--profiles", "p", "--workers", "1")
    run_ok(db, *ARGS, "--workers", "1")
    return db


def test_every_level_is_a_stored_set_and_an_evaluate_batch_on_the_same_scenes(store: Path) -> None:
    with open_store(resolve_url(str(store)), create=False) as s:
        plan = find_sensitivity(s, NAME)
        assert plan is not None
        original = s.load_profiles("p")
        for level in plan.levels[1:]:
            assert s.load_profiles(level.profile_set) == degraded(plan, level, original)  # a rerun draws the same
            assert s.profile_provenance(level.profile_set) == s.profile_provenance("p")
        assert len(s.load_profiles("p~missing=0.5,seed=1")) == len(original) - removed_count(0.5, len(original))
        assert s.load_profiles("p~noise=0.5,seed=1") != original
        config = s.get_study(NAME).config
    assert config["format"] == "delibctl-sensitivity/1"
    assert [lv["batch"] for lv in config["levels"]] == [f"{NAME}~{lv}" for lv in LEVELS]
    assert [lv["profile_set"] for lv in config["levels"]] == ["p", "p~noise=0.5,seed=1", "p~missing=0.5,seed=1"]
    scenes = {}
    for level in LEVELS:
        got = rows(store, "SELECT r.run_index, t.trial_index, t.seed, r.profile_set FROM trials t JOIN runs r "
                          f"ON r.id = t.run_id JOIN studies s ON s.id = r.study_id WHERE s.name = '{NAME}~{level}' "
                          "ORDER BY r.run_index, t.trial_index")
        assert len(got) == 4 and len({r[3] for r in got}) == 1
        scenes[level] = [r[:3] for r in got]
    assert scenes["baseline"] == scenes["noise=0.5"] == scenes["missing=0.5"]


def test_the_report_draws_both_figures_and_the_table(store: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    run_ok(store, "report", "--study", NAME, "--out", str(out))
    for figure in ("sensitivity_noise.png", "sensitivity_missing.png"):
        with Image.open(out / figure) as image:
            assert image.size == REPORT_PIXELS
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "| noise 0 (the set itself) |" in md and "| noise 0.5 |" in md
    assert "| missing 0.5 |" in md and "no significant difference" in md and "sensitivity_noise.png" in md
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    tests = [i["against_level_0"] for items in summary["axes"].values() for i in items if i["level"] > 0]
    assert len(tests) == 2 and all(t["paired_runs"] == 2 and t["test"].startswith("paired") for t in tests)
    from delibctl.report.sensitivity import axis_figure

    for axis in ("noise", "missing"):
        assert_nothing_clipped(axis_figure(summary, axis))
        assert_nothing_clipped(axis_figure({**summary, "profile_set": "a long profile set name " * 4}, axis))


def test_a_report_without_study_and_studies_list_show_the_study_not_its_levels(store: Path, tmp_path: Path) -> None:
    shown = json.loads(run_ok(store, "report", "--out", str(tmp_path / "latest"), "--json").output)
    assert shown["kind"] == "sensitivity" and shown["study"] == NAME
    listed = json.loads(run_ok(store, "studies", "list", "--kind", "sensitivity", "--json").output)
    assert [s["name"] for s in listed] == [NAME] and "3 levels of 'p' x 2 runs x 2 trials" in listed[0]["contents"]


def test_the_store_checks_ok(store: Path) -> None:
    assert check_database(resolve_url(str(store))).ok
    assert run_ok(store, "db", "check").output.startswith("ok:")


def test_resuming_a_finished_study_adds_nothing(store: Path) -> None:
    count = "SELECT (SELECT COUNT(*) FROM trials), (SELECT COUNT(*) FROM samples), (SELECT COUNT(*) FROM profile_sets)"
    before = rows(store, count)
    run_ok(store, "sensitivity", "--profiles", "p", "--resume", "--json")
    assert rows(store, count) == before


def test_resuming_after_the_set_changed_is_refused(store: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy.db"
    with sqlite3.connect(store) as con:  # the WAL into the file, so a file copy is the whole store
        con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    shutil.copy(store, copy)
    run_ok(copy, "train", "--process", "binary", "--trials", "1", "--profiles", "p", "--name", "more", "--workers", "1")
    result = cli(copy, "sensitivity", "--profiles", "p", "--resume")
    assert result.exit_code == 2 and "changed since" in result.output


@pytest.mark.parametrize(("args", "said"), [
    (("--profiles", "nope"), "no profile set named 'nope'"),
    (("--profiles", "p", "--noise", "a"), "--noise: 'a' is not a number"),
    (("--profiles", "p", "--noise", "-1"), "--noise: levels must be finite numbers >= 0"),
    (("--profiles", "p", "--missing", "0.5,2"), "--missing: a fraction of entries is in [0, 1]"),
    (("--profiles", "p", "--missing", "0.5,0.5"), "--missing: 0.5 is given twice"),
    (("--profiles", "p", "--noise", ""), "--noise: expected comma-separated numbers"),
    (("--profiles", "p", "--runs", "1"), f"'{NAME}' is stored already"),
    (("--profiles", "p", "--resume", "--runs", "3"), "--runs: sensitivity study"),
    (("--profiles", "p", "--resume", "--noise", "0.1"), "--noise: sensitivity study"),
    (("--profiles", "q", "--resume", "--name", NAME), "--profiles: sensitivity study"),
    (("--profiles", "p", "--resume", "--name", "other"), "no sensitivity study named 'other'"),
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(store: Path, args: tuple[str, ...], said: str) -> None:
    count = "SELECT (SELECT COUNT(*) FROM studies), (SELECT COUNT(*) FROM trials), (SELECT COUNT(*) FROM profile_sets)"
    before = rows(store, count)
    result = cli(store, "sensitivity", *args, "--trials", "2")
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and said in lines[0], result.output
    assert rows(store, count) == before


def test_no_store_is_created_by_a_refused_command(tmp_path: Path) -> None:
    db = tmp_path / "none.db"
    for args in (("--profiles", "p"), ("--profiles", "p", "--noise", "x")):
        assert cli(db, "sensitivity", *args).exit_code == 2
    assert not db.exists()


def test_an_interrupted_study_resumes_to_what_an_uninterrupted_one_records(store: Path, tmp_path: Path) -> None:
    from delibctl.cli.config_access import load_config
    from delibctl.experiments import sensitivity as sv
    from delibctl.experiments.executor import make_executor

    db = tmp_path / "r.db"
    run_ok(db, "train", "--trials", "3", "--profiles", "p", "--workers", "1")
    seen = []

    def stop_after_five(_result: object) -> None:
        seen.append(_result)
        if len(seen) == 5:  # mid-way through the second level's batch
            raise KeyboardInterrupt

    with open_store(resolve_url(str(db)), create=False) as s:
        original = s.load_profiles("p")
        plan = sv.Sensitivity(NAME, "p", load_config(None, experiment={"seed": 1}), 2, 2, (0.0, 0.5), (0.5,),
                              sv.table_digest(original))
        with make_executor(1) as executor, pytest.raises(KeyboardInterrupt):
            sv.run_sensitivity(s, plan, original, executor, on_trial=stop_after_five)
        assert 0 < sv.trials_left(s, plan) < 12
    run_ok(db, "sensitivity", "--profiles", "p", "--resume")
    trials = ("SELECT s.name, r.run_index, t.trial_index, t.seed, t.outcome, t.modelled_ms FROM trials t "
              "JOIN runs r ON r.id = t.run_id JOIN studies s ON s.id = r.study_id WHERE s.name LIKE 'sensitivity%' "
              "ORDER BY s.name, r.run_index, t.trial_index")
    assert rows(db, trials) == rows(store, trials) and len(rows(db, trials)) == 12
