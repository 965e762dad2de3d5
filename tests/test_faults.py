"""Crash safety, stale runs, concurrent writers and upgrades, with real delibctl processes.

The default run kills a handful of processes and stops a few with SIGINT and SIGTERM;
``pytest -m slow`` does many more (see docs/fault-suite.md for the counts of the last full run).
Set ``DELIBCTL_FAULT_REPORT=path`` to have the counts added to a JSON file.
"""

from __future__ import annotations

import json
import os
import random
import re
import shlex
import signal
import subprocess
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import cliserver
import pytest
from faultlib import (
    DB,
    Proc,
    Scenario,
    Stop,
    Tally,
    at_revision,
    check_after_kill,
    cli_env,
    command,
    compare_with_reference,
    copy_db,
    crash_and_resume,
    export_profiles,
    fill_revision_0001,
    integrity,
    interrupt_and_resume,
    record,
    results,
    revision,
    run_cli,
    stored_trials,
    study_exists,
    table_digest,
    url_of,
    wait_for,
)

from delibctl.experiments.batch import HOLD_AFTER_ENV
from delibctl.store import head_revision
from delibctl.store.check import check_database
from delibctl.store.versions import HOLD_UPGRADE_ENV

SEED = int(os.environ.get("DELIBCTL_FAULT_SEED", "20240605"))

TRAIN = Scenario(
    "train",
    ["train", "--process", "all", "--trials", "4", "--profiles", "fault-p", "--seed", "2", "--name", "ft",
     "--workers", "1", "--json"],
    ["train", "--resume", "ft", "--workers", "1", "--json"],
    study="ft", profile_sets=("fault-p",), trials=12,
)
EVALUATE = Scenario(
    "evaluate --learn",
    ["evaluate", "--selector", "coordinated", "--learn", "--profiles", "fault-e", "--runs", "2", "--trials", "4",
     "--seed", "3", "--name", "fe", "--workers", "1", "--json"],
    ["evaluate", "--resume", "fe", "--workers", "1", "--json"],
    study="fe", profile_sets=("fault-e",), trials=8,
)
EVALUATE_RANDOM = Scenario(
    "evaluate random",
    ["evaluate", "--selector", "random", "--runs", "3", "--trials", "3", "--seed", "4", "--name", "fr",
     "--workers", "1", "--json"],
    ["evaluate", "--resume", "fr", "--workers", "1", "--json"],
    study="fr", trials=9,
)
REPRODUCE = Scenario(
    "reproduce --quick",
    ["reproduce", "--quick", "--seed", "4", "--name", "fq", "--workers", "1", "--json"],
    ["reproduce", "--quick", "--seed", "4", "--name", "fq", "--resume", "--workers", "1", "--json"],
    # 178: what the quick study commits in all, the count its interrupt line gives (the line
    # counts the whole study since the study became one row with its parts, issue 27).
    study="fq:exp1", profile_sets=("fq",), trials=178,
)


# --------------------------------------------------------------------------- references


class References:
    """Uninterrupted runs of each scenario, started in the background when first asked for."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.procs: dict[str, tuple[Path, subprocess.Popen[str]]] = {}

    def start(self, scenario: Scenario) -> Callable[[], Path]:
        if scenario.label not in self.procs:
            db = self.root / f"ref-{len(self.procs)}.db"
            # A fresh interpreter, not one forked by tests/cliserver.py: the runs compared with
            # this reference then differ from it in hash seed too, as two users' commands would.
            popen = subprocess.Popen(command(db, *scenario.fresh), stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True, env=cli_env(), cwd=self.root)
            self.procs[scenario.label] = (db, popen)

        def wait() -> Path:
            db, popen = self.procs[scenario.label]
            _, err = popen.communicate(timeout=600)
            assert popen.returncode == 0, err
            return db

        return wait


@pytest.fixture(scope="session")
def references(tmp_path_factory: pytest.TempPathFactory) -> References:
    return References(tmp_path_factory.mktemp("references"))


def crash_suite(db: DB, references: References, scenario: Scenario, kills: int, seed: int) -> None:
    """Kill ``scenario`` ``kills`` times in the store ``db`` (a SQLite file or a PostgreSQL
    database: conftest.py's ``db_target``), resuming each time; the end equals the reference."""
    reference = references.start(scenario)
    rng = random.Random(seed)
    tally = crash_and_resume(db, scenario, kills, rng, reference)
    print(f"\n{scenario.label}:", *tally.log, sep="\n  ")
    record(kills_survived=tally.kills if not tally.problems else 0, kills=tally.kills,
           trials_reported_saved=tally.reported_saved, samples_lost=tally.samples_lost,
           files_corrupted=tally.corrupted, resumed_to_identical=tally.completions if not tally.problems else 0,
           **{f"kills_{m.replace(' ', '_').replace('-', '_')}": n for m, n in tally.modes.items()})
    assert not tally.problems, "\n".join(tally.problems)
    assert tally.kills >= kills and tally.corrupted == 0 and tally.samples_lost == 0


# --------------------------------------------------------------------------- kills


def test_train_survives_kills_and_resumes_to_identical(db_target: DB, references: References) -> None:
    crash_suite(db_target, references, TRAIN, 4, SEED)


def test_evaluate_survives_kills_and_resumes_to_identical(db_target: DB, references: References) -> None:
    crash_suite(db_target, references, EVALUATE, 3, SEED + 1)


# On PostgreSQL the train and evaluate kills run by default; reproduce's (the same batches
# in sequence, ~6 s) in the slow suite.
@pytest.mark.parametrize("db_target", ["sqlite", pytest.param("postgres", marks=pytest.mark.slow)], indirect=True)
def test_reproduce_survives_kills_and_resumes_to_identical(db_target: DB, references: References) -> None:
    crash_suite(db_target, references, REPRODUCE, 2, SEED + 2)


def test_resume_between_and_at_checkpoints_takes_the_uninterrupted_snapshots(tmp_path: Path) -> None:
    """Killed between checkpoints, and after a checkpoint's trials were committed but before its
    snapshot (the test hook holds inside that commit), a resumed run ends with the very
    snapshots of an uninterrupted one: early checkpoints 1, 3, 10 and blocks of 6, in 12 trials."""
    config = tmp_path / "checkpoints.toml"
    config.write_text("[experiment]\nblock_trials = 6\nearly_checkpoints = [1, 3, 10]\n", encoding="utf-8")
    fresh = ["train", "--process", "binary", "--trials", "12", "--profiles", "cp", "--name", "cp", "--config",
             str(config), "--workers", "1", "--json"]
    scenario = Scenario("checkpoints", fresh, ["train", "--resume", "cp", "--workers", "1", "--json"], "cp", ("cp",))
    ref = tmp_path / "ref.db"
    done = run_cli(ref, *fresh)
    assert done.returncode == 0, done.stderr
    want = sorted({row[2] for row in results(ref)["snapshots"]})
    assert want == [1, 3, 6, 10, 12]
    db = tmp_path / "cut.db"
    # (trials this process commits before it is held and killed, what the store then holds)
    for more, stored, snapped in ((2, 2, [1]), (1, 3, [1]), (3, 6, [1, 3]), (2, 8, [1, 3, 6])):
        proc = Proc(db, scenario.args(db), env=cli_env(**{HOLD_AFTER_ENV: str(more)}))
        assert proc.wait_saved(more, 120), proc.stderr
        assert proc.kill()
        assert stored_trials(db) == {1: list(range(stored))}
        assert sorted({row[2] for row in results(db)["snapshots"]}) == snapped
    finish = run_cli(db, *scenario.resume)
    assert finish.returncode == 0, finish.stderr
    problems, lost = compare_with_reference(db, ref, scenario)
    assert not problems and not lost, problems
    record(kills_survived=4, kills=4, resumed_to_identical=1)


@pytest.mark.slow
@pytest.mark.parametrize(
    "scenario, kills", [(TRAIN, 20), (EVALUATE, 12), (EVALUATE_RANDOM, 8), (REPRODUCE, 8)], ids=lambda x: getattr(x, "label", x)
)
def test_many_kills(tmp_path: Path, references: References, scenario: Scenario, kills: int) -> None:
    crash_suite(tmp_path / "store.db", references, scenario, kills, SEED + 100 + kills)


# --------------------------------------------------------------------------- SIGINT and SIGTERM

INT, TERM = signal.SIGINT, signal.SIGTERM
# Train's 12 trials (3 runs of 4): after the first (a checkpoint's trials committed, its
# snapshot not yet taken); across a run's end; after the very last, before its run is marked
# completed (the line then says 12 of 12, and the printed command completes it).
TRAIN_STOPS = {1: [Stop(INT, 2), Stop(TERM, 10)],
               2: [Stop(INT, 1), Stop(TERM, 5, group=False), Stop(TERM, 6)]}
# The slow variants: every scenario, both worker counts, each signal to the group and alone.
MANY_STOPS = [
    (TRAIN, [Stop(TERM, 1, group=False), Stop(INT, 2, group=False), Stop(TERM, 3), Stop(INT, 6)]),
    (EVALUATE, [Stop(INT, 2), Stop(TERM, 3, group=False), Stop(TERM, 3)]),
    (EVALUATE_RANDOM, [Stop(TERM, 2), Stop(INT, 4, group=False), Stop(TERM, 3, group=False)]),
    # exp1 part-way and at its last trial, the validation batch likewise, the coordinator's runs
    (REPRODUCE, [Stop(INT, 10), Stop(TERM, 26), Stop(INT, 5, group=False), Stop(TERM, 7, group=False), Stop(INT, 10)]),
]


def signal_suite(tmp_path: Path, references: References, scenario: Scenario, stops: list[Stop], workers: int) -> None:
    tally = interrupt_and_resume(tmp_path / "signals.db", scenario, stops, references.start(scenario), workers=workers)
    print(f"\n{scenario.label}, --workers {workers}:", *tally.log, sep="\n  ")
    ok = not tally.problems
    record(signal_stops=tally.kills if ok else 0, signal_stops_tried=tally.kills,
           **{f"signal_stops_{name}": n if ok else 0 for name, n in tally.modes.items()},
           **{f"signal_stops_workers_{workers}": tally.kills if ok else 0},
           trials_reported_saved=tally.reported_saved, samples_lost=tally.samples_lost,
           files_corrupted=tally.corrupted, resumed_to_identical=tally.completions if ok else 0)
    assert ok, "\n".join(tally.problems)
    assert tally.kills == len(stops) and tally.completions == 1


@pytest.mark.parametrize("workers", [1, 2])
def test_train_stopped_by_sigint_and_sigterm_says_so_and_resumes_to_identical(
        tmp_path: Path, references: References, workers: int) -> None:
    """Ctrl-C or SIGTERM, to the process or its group, with or without a pool: exit 130 / 143,
    one line saying what is saved and how to resume, no traceback, no worker left, the run
    interrupted at once; the printed command finishes the batch as if never interrupted."""
    signal_suite(tmp_path, references, TRAIN, TRAIN_STOPS[workers], workers)


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("scenario, stops", MANY_STOPS, ids=lambda x: getattr(x, "label", None))
def test_many_signals(tmp_path: Path, references: References, scenario: Scenario, stops: list[Stop],
                      workers: int) -> None:
    signal_suite(tmp_path, references, scenario, stops, workers)


def test_what_report_tune_and_robustness_say_when_interrupted(tmp_path: Path, references: References,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """Commands with nothing to resume say what was not written; robustness how to finish its
    variants; a signal outside a command's own handling is still one line and 128 + N."""
    from typer.testing import CliRunner

    from delibctl.cli.app import app
    from delibctl.cli.signals import Interrupted

    def interrupt(signum: int) -> Callable[..., None]:
        def stop(*_args: object, **_kwargs: object) -> None:
            raise Interrupted(signum)

        return stop

    db = tmp_path / "done.db"
    copy_db(references.start(REPRODUCE)(), db)
    out = tmp_path / "rep"
    runner = CliRunner()
    monkeypatch.setattr("delibctl.cli.reproduce.settle_imports", lambda *m: None)
    monkeypatch.setattr("delibctl.report.build.build_report", interrupt(TERM))
    done = runner.invoke(app, ["--db", str(db), "report", "--study", "fq", "-o", str(out)])
    assert done.exit_code == 143 and done.stderr.splitlines() == [
        f"interrupted: the report in {out} is not finished; write it with: delibctl --db {db} report --study fq --out {out}"
    ], done.output
    monkeypatch.setattr("delibctl.report.build.build_report", lambda *a, **k: {})
    monkeypatch.setattr("delibctl.kinds.reproduce.study_tables", interrupt(INT))  # printing: after user_errors
    done = runner.invoke(app, ["--db", str(db), "report", "--study", "fq", "-o", str(out)])
    assert done.exit_code == 130 and done.stderr.splitlines() == ["interrupted"], done.output
    monkeypatch.setattr("delibctl.experiments.tuning.tune", interrupt(INT))
    done = runner.invoke(app, ["tune", "--param", "learning.tolerance=0.1,0.2", "--workers", "1"])
    assert done.exit_code == 130 and done.stderr.splitlines() == [
        "interrupted: nothing was saved (tune writes nothing) and its table was not printed"], done.output
    monkeypatch.setattr("delibctl.experiments.study.run_study", interrupt(TERM))
    done = runner.invoke(app, ["--db", str(db), "robustness", "--study", "fq", "--variant", "tolerance*2",
                               "--runs", "1", "--workers", "1"])
    line = done.stderr.splitlines()
    assert done.exit_code == 143 and len(line) == 1, done.output
    said, command = line[0].split("; resume with: ")
    assert said.startswith("interrupted: 0 of ") and said.endswith(" trials of the variants of study 'fq' are saved")
    assert shlex.split(command) == ["delibctl", "--db", str(db), "robustness", "--study", "fq", "--variant",
                                    "tolerance*2", "--runs", "1"]
    record(signal_messages_checked=4)


# --------------------------------------------------------------------------- db upgrade under kills


@pytest.fixture(scope="session")
def revision_0001(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, int], float]:
    """A revision-0001 store big enough that an upgrade takes a while, and one timed upgrade."""
    root = tmp_path_factory.mktemp("rev1")
    pristine = root / "rev1.db"
    at_revision(pristine, "0001")
    counts = fill_revision_0001(pristine, trials=2500, cycles=60)
    timed = root / "timed.db"
    copy_db(pristine, timed)
    started = time.monotonic()
    done = run_cli(timed, "db", "upgrade")
    elapsed = time.monotonic() - started
    assert done.returncode == 0, done.stderr
    assert revision(timed) == head_revision() and table_digest(timed) == table_digest(pristine)
    report = check_database(url_of(timed))
    assert report.ok and report.checked_sets == ["old"], report.violations
    return pristine, counts, elapsed


def upgrade_kills(tmp_path: Path, revision_0001: tuple[Path, dict[str, int], float], kills: int, seed: int) -> None:
    pristine, _, elapsed = revision_0001
    want = table_digest(pristine)
    rng = random.Random(seed)
    problems: list[str] = []
    landed = corrupted = 0
    for i in range(kills):
        work = tmp_path / f"up{i}.db"
        copy_db(pristine, work)
        proc = Proc(work, ["db", "upgrade"])
        mode = ("any moment", "during the backup", "during the migration")[i % 3]
        if mode == "any moment":
            time.sleep(rng.uniform(0.0, elapsed))
        elif mode == "during the backup":
            wait_for(lambda w=work, pr=proc: any(w.parent.glob(w.name + ".bak-*.partial")) or not pr.alive(), 30)
            time.sleep(rng.uniform(0.0, 0.03))
        else:
            wait_for(lambda w=work, pr=proc: any(".partial" not in b.name for b in w.parent.glob(w.name + ".bak-*"))
                     or not pr.alive(), 30)
            time.sleep(rng.uniform(0.0, 0.2))
        if not proc.kill():
            continue
        landed += 1
        state = integrity(work)
        if state != "ok":
            corrupted += 1
            problems.append(f"kill {i} ({mode}): integrity_check: {state}")
            continue
        # Every revision runs in the one transaction: the store is at 0001 or at head, nothing between.
        if revision(work) not in ("0001", head_revision()) or table_digest(work) != want:
            problems.append(f"kill {i} ({mode}): at revision {revision(work)}, data kept: {table_digest(work) == want}")
        for backup in work.parent.glob(work.name + ".bak-*"):
            if ".partial" in backup.name:
                continue  # never renamed into place: not a backup
            if integrity(backup) != "ok" or revision(backup) != "0001" or table_digest(backup) != want:
                corrupted += 1
                problems.append(f"kill {i} ({mode}): backup {backup.name} is not the whole revision-0001 store")
        again = run_cli(work, "db", "upgrade")
        if again.returncode != 0 or revision(work) != head_revision() or table_digest(work) != want:
            problems.append(f"kill {i} ({mode}): the upgrade after the kill: {again.returncode} {again.stderr.strip()}")
        report = check_database(url_of(work))
        if not report.ok:
            problems.append(f"kill {i} ({mode}): db check after upgrading: {report.violations}")
        if list(work.parent.glob(work.name + ".bak-*.partial*")):
            problems.append(f"kill {i} ({mode}): a .partial backup was left after a finished upgrade")
        for f in work.parent.glob(work.name + "*"):
            f.unlink()
    record(kills_survived=landed if not problems else 0, kills=landed, upgrade_kills=landed,
           files_corrupted=corrupted)
    assert not problems, "\n".join(problems)
    assert landed >= kills // 2, f"only {landed} of {kills} kills landed before the upgrade finished"


def test_db_upgrade_survives_kills(tmp_path: Path, revision_0001: tuple[Path, dict[str, int], float]) -> None:
    upgrade_kills(tmp_path, revision_0001, 3, SEED + 3)


@pytest.mark.slow
def test_db_upgrade_survives_many_kills(tmp_path: Path, revision_0001: tuple[Path, dict[str, int], float]) -> None:
    upgrade_kills(tmp_path, revision_0001, 15, SEED + 4)


@pytest.mark.parametrize("signum, point, group", [(INT, "backup", True), (TERM, "migrated", False)],
                         ids=["SIGINT-after-the-backup", "SIGTERM-after-the-migrations"])
def test_db_upgrade_stopped_by_a_signal_upgrades_nothing_and_says_so(
        tmp_path: Path, revision_0001: tuple[Path, dict[str, int], float], signum: int, point: str, group: bool) -> None:
    """Held (the test hook) once its backup is written, or once every migration has run but not
    committed: the store stays at revision 0001 with every row, the backup is whole, and the
    command the line prints upgrades it."""
    pristine, _, _ = revision_0001
    want = table_digest(pristine)
    work = tmp_path / "stop.db"
    copy_db(pristine, work)
    proc = Proc(work, ["db", "upgrade"], env=cli_env(**{HOLD_UPGRADE_ENV: point}))
    assert proc.wait_held(120), proc.stderr
    proc.signal(signum, group=group)
    assert proc.wait() == 128 + signum, proc.stderr
    assert not any("Traceback" in line for line in proc.all_err)
    assert proc.err_lines == [
        f"interrupted: nothing was upgraded (the store is still at revision 0001); upgrade with: delibctl --db {work} db upgrade"
    ]
    assert integrity(work) == "ok" and revision(work) == "0001" and table_digest(work) == want
    backups = list(work.parent.glob(work.name + ".bak-*"))
    assert len(backups) == 1 and ".partial" not in backups[0].name
    assert revision(backups[0]) == "0001" and table_digest(backups[0]) == want
    again = run_cli(work, *shlex.split(proc.err_lines[0].split("upgrade with: ")[1])[3:])
    assert again.returncode == 0, again.stderr
    assert revision(work) == head_revision() and table_digest(work) == want and check_database(url_of(work)).ok
    record(upgrade_signals=1, **{f"upgrade_signals_{signal.Signals(signum).name}": 1})


# --------------------------------------------------------------------------- stale runs


def test_a_profile_set_has_one_learner_at_a_time(db_target: DB) -> None:
    """A second learner into a set another live process is learning into would lose one of
    them's updates: it is refused in one line with nothing written; readers and other sets
    are not held up; once the first process is dead (stale heartbeat) the set is free again.
    On PostgreSQL the processes are two machines' worth of writers to one server."""
    db = db_target
    first = Proc(db, ["train", "--process", "binary", "--trials", "100000", "--profiles", "shared", "--name", "a",
                      "--workers", "1"], nice=19)  # it need only be alive and learning beside the others
    try:
        assert first.wait_saved(1, 120), first.stderr
        before = table_digest(db)
        for args in (["train", "--process", "quantitative", "--trials", "2", "--profiles", "shared", "--name", "b"],
                     ["evaluate", "--selector", "coordinated", "--learn", "--profiles", "shared", "--runs", "1",
                      "--trials", "2", "--name", "c"]):
            second = run_cli(db, *args, "--workers", "1")
            assert second.returncode == 2, second.stderr
            assert second.stderr.strip().splitlines() == [
                "error: profile set 'shared' is being learnt into by run 'a' "
                + second.stderr.split("by run 'a' ", 1)[1].strip()]
            assert "wait for it, or learn into another set" in second.stderr
        assert not study_exists(db, "b") and not study_exists(db, "c")
        after = table_digest(db)  # the first learner goes on writing its run, trials and profiles
        assert [after[t] for t in ("studies", "knowledge")] == [before[t] for t in ("studies", "knowledge")]
        assert set(runs_by_name(db, None)) == {"a"}
        reader = run_cli(db, "evaluate", "--selector", "coordinated", "--profiles", "shared", "--runs", "1",
                         "--trials", "2", "--name", "r", "--workers", "1")
        other = run_cli(db, "train", "--process", "binary", "--trials", "2", "--profiles", "other", "--name", "o",
                        "--workers", "1")
        assert reader.returncode == 0 and other.returncode == 0, reader.stderr + other.stderr
        assert first.alive()
        assert first.kill()
    finally:
        first.kill()
    time.sleep(0.6)
    taken = run_cli(db, "train", "--process", "binary", "--trials", "2", "--profiles", "shared", "--name", "b",
                    "--workers", "1", env=cli_env(DELIBCTL_STALE_S="0.5"))
    assert taken.returncode == 0, taken.stderr
    record(kills_survived=1, kills=1)


def test_a_set_being_learnt_into_is_not_reset_or_imported_over(tmp_path: Path) -> None:
    """`profiles reset` and `profiles import --replace` of a set a live run is learning into
    would be undone by the learner's next commit (it writes the set as it learnt it): both are
    refused in one line that names the run, the set unchanged; once the learner is dead and
    stale, both go through."""
    from delibctl.cli.profile_files import profiles_to_json
    from delibctl.coordination.profiles import ProcessProfile, ProfileTable

    db = tmp_path / "busy.db"
    other = tmp_path / "other.json"
    other.write_text(profiles_to_json("other", ProfileTable({(0, "binary", 10.0): ProcessProfile(0.5, 1)})))
    # Held after 2 committed trials until killed (the test hook), so it is mid-run however fast
    # the machine; the commands below take it as live for an hour after its last heartbeat.
    first = Proc(db, ["train", "--process", "binary", "--trials", "100", "--profiles", "shared", "--name", "a",
                      "--workers", "1"], env=cli_env(**{HOLD_AFTER_ENV: "2"}))
    live = cli_env(DELIBCTL_STALE_S="3600")
    try:
        assert first.wait_saved(2, 120), first.stderr
        before = export_profiles(db, "shared")
        for args, action in ((["profiles", "reset", "shared", "--yes"], "reset"),
                             (["profiles", "import", str(other), "--name", "shared", "--replace"], "import into")):
            refused = run_cli(db, *args, env=live)
            assert refused.returncode == 2 and refused.stdout == "", refused.stdout + refused.stderr
            lines = refused.stderr.strip().splitlines()
            assert len(lines) == 1 and re.fullmatch(
                rf"error: cannot {action} profile set 'shared': run 'a' is learning into it \(last heard from \d+ s "
                rf"ago\) and its next commit would undo the {action.split()[0]}; wait for it to finish, or if its "
                r"process died, retry in \d+ s, when it counts as stale \(no heartbeat for 3600 s, "
                r"\$DELIBCTL_STALE_S\)", lines[0]), lines
        assert export_profiles(db, "shared") == before
        assert first.alive()
        assert first.kill()
    finally:
        first.kill()
    dead = cli_env(DELIBCTL_STALE_S="0")  # any heartbeat is stale: the killed learner holds nothing
    reset = run_cli(db, "profiles", "reset", "shared", "--yes", env=dead)
    assert reset.returncode == 0 and reset.stdout.strip() == "profile set 'shared' reset", reset.stderr
    assert json.loads(run_cli(db, "profiles", "show", "shared", "--json", env=dead).stdout) == []
    imported = run_cli(db, "profiles", "import", str(other), "--name", "shared", "--replace", env=dead)
    assert imported.returncode == 0, imported.stderr
    assert len(json.loads(run_cli(db, "profiles", "show", "shared", "--json", env=dead).stdout)) == 1
    record(kills_survived=1, kills=1)


def runs_by_name(db: DB, stale_s: str | None) -> dict[str, str]:
    env = cli_env() if stale_s is None else cli_env(DELIBCTL_STALE_S=stale_s)
    listed = run_cli(db, "runs", "list", "--json", env=env)
    assert listed.returncode == 0, listed.stderr
    return {r["name"]: r["status"] for r in json.loads(listed.stdout)}


@pytest.mark.parametrize("db_target", ["sqlite", pytest.param("postgres", marks=pytest.mark.slow)], indirect=True)
def test_killed_run_shows_interrupted_once_stale_and_resume_finishes_it(db_target: DB) -> None:
    db = db_target
    # The batch holds after 2 of its 4 trials until it is killed (the test hook): waiting for
    # the "saved" lines alone raced the batch's end, and a kill after it found 'completed'.
    proc = Proc(db, ["train", "--process", "binary", "--trials", "4", "--profiles", "s", "--name", "st", "--workers", "1"],
                env=cli_env(**{HOLD_AFTER_ENV: "2"}))
    assert proc.wait_saved(2, 120), proc.stderr
    assert proc.kill()
    tally = Tally()
    check_after_kill(db, proc, Scenario("stale", [], [], "st", ("s",)), tally)
    assert not tally.problems, tally.problems
    assert stored_trials(db) == {1: [0, 1]}
    assert runs_by_name(db, None) == {"st": "running"}  # the default 120 s have not passed
    shown = run_cli(db, "runs", "show", "st", "--json", env=cli_env(DELIBCTL_STALE_S="0.5"))
    assert shown.returncode == 0 and json.loads(shown.stdout)["status"] in ("running", "interrupted")
    time.sleep(0.6)
    assert runs_by_name(db, "0.5") == {"st": "interrupted"}
    bad = run_cli(db, "runs", "list", env=cli_env(DELIBCTL_STALE_S="soon"))
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        "error: DELIBCTL_STALE_S: expected a number of seconds, got 'soon'"]
    resumed = run_cli(db, "train", "--resume", "st", "--workers", "1", "--json")
    assert resumed.returncode == 0, resumed.stderr
    assert runs_by_name(db, "0") == {"st": "completed"}
    assert stored_trials(db) == {1: [0, 1, 2, 3]}
    assert check_database(url_of(db)).checked_sets == ["s"]
    record(kills_survived=1, kills=1)


def test_the_hold_hook_is_off_unless_set_and_says_a_bad_value(monkeypatch: pytest.MonkeyPatch) -> None:
    from delibctl.experiments.batch import _hold_after

    monkeypatch.delenv(HOLD_AFTER_ENV, raising=False)
    assert _hold_after() is None
    monkeypatch.setenv(HOLD_AFTER_ENV, " 3 ")
    assert _hold_after() == 3
    for bad in ("0", "-1", "soon", "2.5"):
        monkeypatch.setenv(HOLD_AFTER_ENV, bad)
        with pytest.raises(ValueError, match=f"^{HOLD_AFTER_ENV}: expected a number of trials >= 1, got '"):
            _hold_after()


def test_a_live_run_marked_stale_is_running_again_at_its_next_commit(store_url: str) -> None:
    from delibctl.config import DEFAULT
    from delibctl.store import Store
    from delibctl.trial import CycleRecord, Sample, TrialResult

    with Store.open(store_url, create=True) as store:
        run = store.create_run(name="r", kind="evaluate", selector="random", process=None, profile_set=None,
                               learn=False, config=DEFAULT.to_dict(), seed=1, run_index=1, trials_planned=2)
        assert store.mark_stale_runs(0.0) == ["r"] and store.get_run("r").status == "interrupted"
        cycle = CycleRecord(0, 0.0, 3, "binary", 10.0, "random", (0.0, 0.0), (0.0, 0.0), 0.1, 10.0, 0.1, 0, False)
        trial = TrialResult(seed=5, outcome="goal", duration_s=0.2, steps=200, extra_steps=0, modelled_ms=10.0,
                            cycles=(cycle,), samples=(Sample(0, 3, "binary", 10.0, 0.1, 10.0, 0.1, False, True),))
        store.save_trials(run, [(0, trial)], None, None, None)
        assert store.get_run("r").status == "running"
        with pytest.raises(ValueError):
            store.mark_stale_runs(float("nan"))
        assert store.mark_stale_runs(1e308) == []


# --------------------------------------------------------------------------- concurrency


def writers_and_readers(db: Path, make_writers: Callable[[int, float], list[list[str]]], readers: list[list[str]],
                        rounds: int = 4, scale: float = 1.0) -> tuple[list[Proc], list[str]]:
    """Start writers all at once; while any writes, run every reader (each a real process, all at
    once). If a reader outlived the writers, another round follows with writers made longer (by
    ``scale``, from the trial rate and reader times measured), until each reader has run while a
    writer wrote."""
    every: list[Proc] = []
    problems: list[str] = []
    overlapped: Counter[int] = Counter()
    for round_ in range(rounds):
        procs = [Proc(db, args) for args in make_writers(round_, scale)]
        every += procs
        wait_for(lambda ps=procs: any(p.saved for p in ps) or not any(p.alive() for p in ps), 120, every=0.005)
        first = time.monotonic()
        slowest = 0.0
        while any(p.alive() for p in procs):
            t0 = time.monotonic()
            started = [(i, cliserver.popen(command(db, *args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                           text=True, env=cli_env(), cwd=db.parent)) for i, args in enumerate(readers)]
            for i, reader in started:
                _, err = reader.communicate(timeout=120)
                if reader.returncode != 0:
                    problems.append(f"reader {readers[i]} while writing: exit {reader.returncode}: {err.strip()}")
                if any(p.alive() for p in procs):  # a writer was still writing when the reader ended
                    overlapped[i] += 1
            slowest = max(slowest, time.monotonic() - t0)
        lasted = max(max((p.saved_at[-1] for p in procs if p.saved_at), default=first) - first, 0.05)
        for p in procs:
            p.wait()
            if p.popen.returncode != 0:
                lines = p.stderr.strip().splitlines()
                if not (lines and lines[-1].startswith("error: database is busy") and "Traceback" not in p.stderr):
                    problems.append(f"writer {p.args}: exit {p.popen.returncode}: {p.stderr[-1500:]}")
        print(f"round {round_}: scale {scale:.1f}, writers lasted {lasted:.2f} s after the first commit, "
              f"slowest reader round {slowest:.2f} s, overlapped {dict(overlapped)}")
        if all(overlapped[i] for i in range(len(readers))):
            break
        scale *= min(50.0, max(2.0, 1.5 * (slowest + 0.5) / lasted))
    for i, args in enumerate(readers):
        if not overlapped[i]:
            problems.append(f"reader {args} never ran while a writer was writing ({rounds} rounds)")
    record(reader_runs_during_writes=sum(overlapped.values()))
    return every, problems


def _learns_into(args: list[str]) -> str | None:
    return args[args.index("--profiles") + 1] if args[0] == "train" or "--learn" in args else None


def check_writers(db: DB, procs: list[Proc]) -> list[str]:
    problems: list[str] = []
    state = integrity(db)
    if state != "ok":
        record(files_corrupted=1)
        return [f"integrity_check: {state}"]
    report = check_database(url_of(db))
    problems += [f"db check: {v}" for v in report.violations]
    stored = stored_trials(db)
    lost = 0
    for p in procs:
        missing = [(r, t) for r, t in p.saved if t not in stored.get(r, [])]
        lost += len(missing)
        if missing:
            problems.append(f"writer {p.args}: reported saved but not stored: {missing}")
        dupes = len(p.saved) - len(set(p.saved))
        if dupes:
            problems.append(f"writer {p.args}: {dupes} trials reported saved twice")
        target = _learns_into(p.args)
        if p.popen.returncode == 0 and target is not None and target not in report.checked_sets:
            problems.append(f"profile set {target!r} is not a replay of its samples")
    res = results(db)
    for name, run in res["runs"].items():
        if run["status"] == "completed" and [t[0] for t in run["trials"]] != list(range(len(run["trials"]))):
            problems.append(f"run {name!r}: trials {[t[0] for t in run['trials']]}")
    record(samples_lost=lost)
    return problems


def test_two_writers_race_to_create_one_new_file(db_target: DB) -> None:
    # No store yet (no file; an empty database): both writers build the schema at once, one
    # waits. On PostgreSQL: two machines' first commands against one new server database.
    db = db_target
    writers = [
        ["train", "--process", "binary", "--trials", "6", "--profiles", "na", "--name", "na", "--workers", "1"],
        ["train", "--process", "quantitative", "--trials", "4", "--profiles", "nb", "--name", "nb", "--workers", "1"],
    ]
    procs = [Proc(db, args) for args in writers]
    for p in procs:
        assert p.wait() == 0, p.stderr
    problems = check_writers(db, procs)
    record(concurrent_writers=len(procs), concurrent_writer_tests=1)
    assert not problems, "\n".join(problems)
    assert {n: len(r["trials"]) for n, r in results(db)["runs"].items()} == {"na": 6, "nb": 4}
    assert check_database(url_of(db)).checked_sets == ["na", "nb"]


def test_two_trains_write_one_file_while_report_and_profiles_read(tmp_path: Path, references: References) -> None:
    db = tmp_path / "busy.db"
    copy_db(references.start(REPRODUCE)(), db)  # a store with a finished quick study to report on
    sizes: list[tuple[int, int]] = []

    def writers(r: int, scale: float) -> list[list[str]]:
        sizes.append((round(60 * scale), round(40 * scale)))
        a, b = sizes[-1]
        return [
            ["train", "--process", "binary", "--trials", str(a), "--profiles", f"wa{r}", "--name", f"wa{r}", "--workers", "1"],
            ["train", "--process", "quantitative", "--trials", str(b), "--profiles", f"wb{r}", "--name", f"wb{r}",
             "--workers", "1"],
        ]

    readers = [["report", "--study", "fq", "-o", str(tmp_path / "rep")], ["profiles", "show", "wa0", "--json"],
               ["runs", "list", "--json"], ["db", "check"]]
    # Scale 5: the writers outlast a round of the four readers beside them by about half
    # (measured 2026-12-24 on 2 cores, the readers forked by tests/cliserver.py: 16.8 s of
    # writing at scale 10 against a reader round of 5.2 s, the readers and writers slowing alike
    # on a loaded host); if the readers outlive the writers all the same, a second round
    # follows, sized from the first.
    procs, problems = writers_and_readers(db, writers, readers, scale=5.0)
    problems += check_writers(db, procs)
    record(concurrent_writers=len(procs), concurrent_writer_tests=1)
    assert not problems, "\n".join(problems)
    assert all(p.popen.returncode == 0 for p in procs), "with a 10 s busy timeout every writer should finish"
    res = results(db)
    for r, size in enumerate(sizes):
        assert (len(res["runs"][f"wa{r}"]["trials"]), len(res["runs"][f"wb{r}"]["trials"])) == size
    assert (tmp_path / "rep" / "report.md").exists()


@pytest.mark.slow
def test_four_writers_at_once_lose_nothing(tmp_path: Path, references: References) -> None:
    db = tmp_path / "four.db"
    writers = [
        ["train", "--process", p, "--trials", "400", "--profiles", f"w{i}", "--name", f"w{i}", "--workers", "1"]
        for i, p in enumerate(("binary", "qualitative", "quantitative", "binary"))
    ]
    procs, problems = writers_and_readers(db, lambda r, scale: writers if r == 0 else [],
                                          [["runs", "list", "--json"], ["profiles", "show", "w0", "--json"]], rounds=1)
    problems += check_writers(db, procs)
    # Each writer's results equal the same command run alone.
    solo = tmp_path / "solo.db"
    for args in writers:
        done = run_cli(solo, *args)
        assert done.returncode == 0, done.stderr
    got, want = results(db), results(solo)
    for p, name in zip(procs, ("w0", "w1", "w2", "w3")):
        if p.popen.returncode == 0 and got["runs"][name] != want["runs"][name]:
            problems.append(f"writer {name}: results differ from the same batch run alone")
    record(concurrent_writers=len(writers), concurrent_writer_tests=1)
    assert not problems, "\n".join(problems)
