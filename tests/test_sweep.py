"""delibctl sweep (issue 13): the study at every point of a grid, resumable, and reported."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest
from faultlib import Proc, cli_env, run_cli
from PIL import Image
from support import TINY_STUDY, cli

from delibctl.config import DEFAULT
from delibctl.experiments.sweep import SweepError, parse_grid, plan
from delibctl.report.figures import DPI, FIGSIZE

REPORT_PIXELS = (int(FIGSIZE[0] * DPI), int(FIGSIZE[1] * DPI))  # every report figure's size

GRID = ["--grid", "learning.alpha=0.1,0.3", "--grid", "learning.tolerance=0.05,0.2"]


# A sweep summarises the coordinator at each point: its points evaluate only the coordinator
# (the tiny study's other 15 selectors were four fifths of a point's trials, and the reports of
# a study with every selector are test_reproduce_report's).
SWEEP_STUDY = TINY_STUDY.replace("[experiment]\n", '[experiment]\nselectors = ["coordinated"]\nfixed_arms = false\n')


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(SWEEP_STUDY, encoding="utf-8")
    return path


def test_grid_values_are_read_as_toml_and_bad_grids_are_named() -> None:
    assert parse_grid("learning.alpha=0.1,0.3") == ("learning.alpha", (0.1, 0.3))
    assert parse_grid("evaluation.measure=cycle,horizon") == ("evaluation.measure", ("cycle", "horizon"))
    assert parse_grid("experiment.runs=2,3") == ("experiment.runs", (2, 3))
    for bad, said in (("alpha=0.1", "a key is SECTION.SETTING"), ("learning.alpha", "expected KEY=V1,V2"),
                      ("learning.alpha=0.1,0.1", "given twice"), ("learning.alpha=0.1,", "an empty value")):
        with pytest.raises(SweepError, match=said):
            parse_grid(bad)
    with pytest.raises(SweepError, match="learning.nonsense: no such setting"):
        plan("s", DEFAULT, [("learning.nonsense", (1, 2))])
    with pytest.raises(SweepError, match="learning.alpha"):
        plan("s", DEFAULT, [("learning.alpha", (0.1, -1.0))])  # the config's own check, before anything runs
    with pytest.raises(SweepError, match="not swept"):
        plan("s", DEFAULT, [("experiment.seed", (1, 2))])


def test_the_points_are_the_cartesian_product_with_readable_names() -> None:
    sweep = plan("s", DEFAULT, [parse_grid("learning.alpha=0.1,0.3"), parse_grid("learning.tolerance=0.05,0.2")])
    assert [p.name for p in sweep.points] == ["s@alpha=0.1,tolerance=0.05", "s@alpha=0.1,tolerance=0.2",
                                              "s@alpha=0.3,tolerance=0.05", "s@alpha=0.3,tolerance=0.2"]
    assert [(p.cfg.learning.alpha, p.cfg.learning.tolerance) for p in sweep.points] == [
        (0.1, 0.05), (0.1, 0.2), (0.3, 0.05), (0.3, 0.2)]
    assert all(p.cfg.experiment.seed == DEFAULT.experiment.seed for p in sweep.points)  # the same scenes
    again = type(sweep).from_dict("s", json.loads(json.dumps(sweep.to_dict())))
    assert again == sweep


def test_a_2x2_sweep_with_replicates_runs_every_point_and_reports_them(tmp_path: Path, tiny: Path) -> None:
    db = tmp_path / "s.db"
    result = cli(db, "sweep", "sw", *GRID, "--replicates", "2", "--config", str(tiny), "--workers", "1", "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert [p["overrides"] for p in summary["points"]] == [
        {"learning.alpha": a, "learning.tolerance": t} for a in (0.1, 0.3) for t in (0.05, 0.2)]
    assert all(p["recorded"] and p["runs"] == 4 for p in summary["points"])  # 2 replicates x 2 runs
    listed = json.loads(cli(db, "studies", "list", "--kind", "sweep", "--json").stdout)
    assert [s["name"] for s in listed] == ["sw"] and listed[0]["contents"].startswith("4 points")
    # Each point is a group of replicate studies, with its settings.
    point = json.loads(cli(db, "report", "--study", "sw@alpha=0.3,tolerance=0.2", "--json", "--out",
                           str(tmp_path / "point")).stdout)
    assert point["kind"] == "group" and len(point["replicates"]) == 2
    out = tmp_path / "report"
    reported = cli(db, "report", "--study", "sw", "--out", str(out))
    assert reported.exit_code == 0, reported.output
    assert "sweep sw" in reported.stdout and "sw@alpha=0.1,tolerance=0.05" in reported.stdout
    figures = sorted(p.name for p in out.glob("*.png"))
    assert figures == ["reasoning_vs_learning_alpha.png", "reasoning_vs_learning_tolerance.png",
                       "success_vs_learning_alpha.png", "success_vs_learning_tolerance.png"]
    for name in figures:
        assert Image.open(out / name).size == REPORT_PIXELS
    md = (out / "report.md").read_text(encoding="utf-8")
    assert md.count("| sw@") == 4
    # With nothing named, the report is of the newest subject (subjects.latest, which `report`
    # calls; tests/test_everyday.py runs that report): the sweep, not its last point.
    from delibctl.experiments.subjects import latest
    from delibctl.store import open_store, resolve_url

    with open_store(resolve_url(str(db)), create=False) as store:
        newest = latest(store)
    assert newest is not None and (newest.name, newest.kind) == ("sw", "sweep")


def test_refusals_name_the_problem_and_write_nothing(tmp_path: Path, tiny: Path) -> None:
    db = tmp_path / "s.db"
    for args, said in ((["sweep", "sw"], "--grid: give at least one"),
                       (["sweep", "sw", "--grid", "learning.alpha"], "expected KEY=V1,V2"),
                       (["sweep", "sw", "--grid", "learning.nope=1,2"], "learning.nope: no such setting"),
                       (["sweep", "sw", "--resume"], "no database at")):
        result = cli(db, *args)
        assert result.exit_code == 2 and said in result.stderr, (args, result.output)
        assert len(result.stderr.strip().splitlines()) == 1
    assert not db.exists()
    ok = cli(db, "sweep", "sw", "--grid", "learning.alpha=0.1,0.3", "--config", str(tiny), "--workers", "1", "--json")
    assert ok.exit_code == 0, ok.output
    again = cli(db, "sweep", "sw", "--grid", "learning.alpha=0.1,0.3", "--config", str(tiny))
    assert again.exit_code == 2 and "sweep 'sw' exists: pass --resume" in again.stderr
    other = cli(db, "sweep", "sw", "--resume", "--grid", "learning.alpha=0.2,0.3")
    assert other.exit_code == 2 and "--grid: sweep 'sw' was started with --grid learning.alpha=0.1,0.3" in other.stderr
    done = cli(db, "sweep", "sw", "--resume", "--json")  # finished: nothing left, the same summary
    assert done.exit_code == 0 and json.loads(done.stdout) == json.loads(ok.stdout)


@pytest.mark.slow  # two sweeps and a resume: ~40 s
def test_a_sweep_killed_mid_point_resumes_to_the_identical_result(tmp_path: Path, tiny: Path) -> None:
    args = ["sweep", "sw", "--grid", "learning.alpha=0.1,0.3", "--config", str(tiny), "--workers", "1"]
    reference = tmp_path / "ref.db"
    made = run_cli(reference, *args)
    assert made.returncode == 0, made.stderr
    db = tmp_path / "s.db"
    proc = Proc(db, args, env=cli_env(DELIBCTL_TEST_HOLD_AFTER="3"))
    assert proc.wait_held(300), proc.stderr()
    proc.signal(signal.SIGKILL, group=True)
    proc.wait()
    resumed = run_cli(db, "sweep", "sw", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    prints = [json.loads(run_cli(d, "db", "fingerprint", "--json").stdout)["sha256"] for d in (reference, db)]
    assert prints[0] == prints[1]
