"""What ``delibctl report`` says, from Python: a study's or batch's tables (:func:`summary`), the
tests between two or more (:func:`compare`), the report folder itself (:func:`report`). Each
calls the code the command calls; nothing here computes a statistic of its own."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from delibctl.api.stored import Records, as_table

if TYPE_CHECKING:
    from delibctl.experiments.subjects import Subject
    from delibctl.store.interface import ExperienceStore


def subjects(store: ExperienceStore, names: Sequence[str]) -> list[Subject]:
    """The stored subjects called ``names``, as ``report --study`` resolves them; a name the
    store cannot report is a StoreError saying what it has."""
    from delibctl.experiments import subjects as sj
    from delibctl.store.errors import StoreError

    if not names:
        raise ValueError("name at least one study or batch")
    repeated = sorted({n for n in names if list(names).count(n) > 1})
    if repeated:
        raise ValueError(f"{repeated[0]!r} is named more than once")
    out = []
    for name in names:
        try:
            out.append(sj.resolve(store, name))
        except ValueError as exc:  # nothing by that name, or a part reported with its owner
            raise StoreError(str(exc)) from None
    return out


def pick(tables: dict[str, Records], table: str | None, what: str) -> Records:
    """One of ``tables`` (the first unless named); a name it lacks is a ValueError naming them."""
    if table is None:
        return next(iter(tables.values()), [])
    if table not in tables:
        raise ValueError(f"{what} has no table {table!r} (it has {', '.join(repr(t) for t in tables)})")
    return tables[table]


def summary_tables(store: ExperienceStore, name: str) -> dict[str, Records]:
    """Every table ``report`` prints of the study or batch ``name``, by table name."""
    from delibctl.experiments import subjects as sj
    from delibctl.kinds.base import kind_of

    subject = subjects(store, [name])[0]
    return kind_of(subject.kind).records(sj.summary(store, subject))  # type: ignore[no-any-return]


def summary(store: ExperienceStore, name: str, table: str | None = None, *, as_frame: bool = False) -> Any:
    """A table ``delibctl report --study NAME`` prints, numbers as numbers, each 95% interval as
    ``x``, ``x_low``, ``x_high``. ``table``: a study's or group's ``"selectors"`` (the default;
    a group's each replicate and the pooled rows) or ``"claims"``; an evaluate batch's
    ``"selectors"`` or ``"runs"``; a train batch's ``"training"`` or ``"learning_curve"``;
    other kinds (sweep, sensitivity, seeds) their printed table, under the kind's name."""
    records = pick(summary_tables(store, name), table, repr(name))
    return as_table(records, as_frame, list(records[0]) if records else ())


PAIR = ("a", "a_selector", "b", "b_selector", "test", "paired_runs", "alternative")
TEST_COLUMNS = (*PAIR, "interceptions_diff_pct", "interceptions_diff_low", "interceptions_diff_high",
                "interceptions_p", "interceptions_verdict", "time_ratio", "time_p", "time_verdict")


def tests_records(comparison: dict[str, Any]) -> Records:
    """The comparison's tests as records, with the verdict words the report uses."""
    from delibctl.report.subjects import verdict_of

    out = []
    for t in comparison["tests"]:
        ci = t.get("interceptions_diff_ci") or {}
        out.append({**{k: t[k] for k in PAIR}, "interceptions_diff_pct": t["interceptions_diff_pct"],
                    "interceptions_diff_low": ci.get("low"), "interceptions_diff_high": ci.get("high"),
                    "interceptions_p": t["interceptions_p"],
                    "interceptions_verdict": verdict_of(t["interceptions_p"]), "time_ratio": t["time_ratio"],
                    "time_p": t["time_p"], "time_verdict": verdict_of(t["time_p"])})
    return out


def side_by_side(comparison: dict[str, Any]) -> Records:
    """Every selector of every subject, as ``summary``'s selectors table with a ``subject``."""
    from delibctl.kinds.records import selector_records

    out = []
    for part in comparison["subjects"]:
        mine = {r["selector"]: r for r in comparison["experiment2"] if r["subject"] == part["name"]}
        if mine:
            ceiling = comparison["ceilings"].get(part["name"])
            rows = selector_records({"experiment2": mine, "ceiling": ceiling})
            out += [{"subject": part["name"], **row} for row in rows]
    return out


def compare(store: ExperienceStore, a: str, b: str, *more: str, table: str = "tests",
            as_frame: bool = False) -> Any:
    """What ``delibctl report --study A --study B`` tests: each selector both ran against
    itself (two evaluate batches of different selectors against each other), two-sided at 5%,
    paired over the runs that played the same scenes, else Welch. ``table="tests"`` (the
    default): per pair the difference in interceptions (points, with its interval when
    paired), the ratio of reasoning times, their p-values and the report's verdicts;
    ``table="selectors"``: every selector of each side with its intervals."""
    from delibctl.experiments import subjects as sj

    tables = {"tests": tests_records, "selectors": side_by_side}
    if table not in tables:
        raise ValueError(f"compare has no table {table!r} (it has 'tests', 'selectors')")
    comparison = sj.compare(store, subjects(store, [a, b, *more]))
    records = tables[table](comparison)
    columns = TEST_COLUMNS if table == "tests" else (list(records[0]) if records else ())
    return as_table(records, as_frame, columns)


def report(store: ExperienceStore, name: str | Sequence[str], out: str | Path = "report", *,
           workers: int | None = 1) -> list[Path]:
    """``delibctl report --study NAME -o OUT``: the same folder, written by the same code (figures,
    report.md, report.html, summary.json); several names (a list) are ``--study A --study B``'s
    comparison. Returns the files written, sorted. ``workers``: processes drawing a study's
    figures (None: one per core)."""
    from delibctl.kinds.base import Where, write_report

    chosen = subjects(store, [name] if isinstance(name, str) else list(name))
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"out: {folder} exists and is not a directory")
    folder.mkdir(parents=True, exist_ok=True)
    before = {p: p.stat().st_mtime_ns for p in folder.iterdir() if p.is_file()}
    start = time.time_ns()
    write_report(store, chosen, folder, Where(workers))
    return sorted(p for p in folder.iterdir() if p.is_file()
                  and (p not in before or p.stat().st_mtime_ns != before[p] or p.stat().st_mtime_ns >= start))
