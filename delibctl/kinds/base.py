"""The interface every study kind implements (docs/architecture.md, "add a study kind")."""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore
    from delibctl.store.records import StudyInfo


class Table(NamedTuple):
    """One terminal table of a summary: what ``report`` prints."""

    title: str
    columns: Sequence[str]
    rows: Sequence[Sequence[str]]
    caption: str | None = None  # what the table's words and counts mean, under it


class Where(NamedTuple):
    """Where a report's figures are drawn: ``make_executor``'s workers, executor and scheduler."""

    workers: int | None = None
    executor: str = "local"
    scheduler: str | None = None


class StudyKind:
    """A kind of study row. ``name`` is what its rows record in the ``kind`` column; a kind's
    parts (batches, members, points, levels) are the rows whose parent is its row.

    Subclasses give :meth:`summary` (everything the report shows, computed from the store: a
    dict with at least ``kind``, ``study`` and ``config``), :meth:`contents` (a few words for
    ``studies list``), :meth:`write_report` (the report folder) and :meth:`tables` (what the
    terminal shows); :meth:`records`, :meth:`json_view` and :meth:`members` have defaults.
    """

    name: ClassVar[str]
    help: ClassVar[str] = ""  # one line, for `studies list --kind`'s help
    # Whether a row of this kind that is another's part (a sweep's point, a variant of a study)
    # can still be reported alone; a study's batches cannot (their study is reported).
    reported_as_part: ClassVar[bool] = True
    # The kind's figures as a catalogue (report/catalogue.py's Figures): "module:function" of a
    # summary, imported when asked; None: the kind shows its tables only.
    figures_of: ClassVar[str | None] = None

    def summary(self, store: ExperienceStore, info: StudyInfo) -> dict[str, Any]:
        raise NotImplementedError

    def contents(self, store: ExperienceStore, info: StudyInfo) -> str:
        return ""

    def trials_planned(self, info: StudyInfo) -> int | None:
        """The trials the row's plan holds in all, where its config says; None: only its runs
        say, and a run not created yet (a later process of a running train) counts nothing."""
        return None

    def write_report(self, store: ExperienceStore, summary: dict[str, Any], out: Path, where: Where) -> dict[str, Any]:
        """Write ``out``'s report of ``summary``; returns what to print (the summary, or a
        fuller one the report computed on the way)."""
        raise NotImplementedError

    def report(self, store: ExperienceStore, info: StudyInfo, out: Path, where: Where) -> dict[str, Any]:
        """``delibctl report``'s folder of the row ``info``: its summary, headed by the tags and
        note a researcher wrote (``delibctl batches tag / note``), written by
        :meth:`write_report`; returns what to print. A kind whose report can overlap computing
        the summary with drawing overrides it."""
        from delibctl.report.markdown import written_of

        return self.write_report(store, {**self.summary(store, info), "written": written_of(info)}, out, where)

    def tables(self, summary: dict[str, Any]) -> list[Table]:
        raise NotImplementedError

    def figures(self, summary: dict[str, Any]) -> dict[str, Any]:
        """Each figure of ``summary`` by file name: (caption, draw(summary, store)); {} if none."""
        return {} if self.figures_of is None else load(self.figures_of)(summary)  # type: ignore[no-any-return]

    def records(self, summary: dict[str, Any]) -> dict[str, list[dict[str, Any]]]:
        """The summary's tables as records by name, numbers as numbers with each interval's
        ``_low`` and ``_high`` (``api.summary``); by default the printed tables' cells."""
        from delibctl.kinds.records import table_records

        return table_records(self.name, self.tables(summary))

    def json_view(self, summary: dict[str, Any]) -> dict[str, Any]:
        """What ``report --json`` prints of the summary."""
        return {k: v for k, v in summary.items() if k != "parts"}

    def members(self, store: ExperienceStore, info: StudyInfo) -> list[StudyInfo]:
        """The rows that are this row's parts, oldest first."""
        return store.list_studies(parent=info.name)


def load(target: str) -> Any:
    """``"module:attr"``, imported when asked: a kind reaches the report only when it reports."""
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


class PlannedKind(StudyKind):
    """A kind whose row's config is a plan, declared rather than written out: each part named
    ``"module:attr"`` (imported when used).

    ``plan``: the plan's class (``from_dict(name, config)``); ``summariser``: a function of
    (store, plan) giving the summary; ``builder``: a function of (summary, out) writing the
    report folder; ``columns`` and ``rows``: the terminal table's columns and its rows of a
    summary; ``title``: the table's title, formatted with the summary's keys.
    """

    plan: ClassVar[str]
    summariser: ClassVar[str]
    builder: ClassVar[str]
    columns: ClassVar[str]
    rows: ClassVar[str]
    title: ClassVar[str]

    def read_plan(self, info: StudyInfo) -> Any:
        return load(self.plan).from_dict(info.name, info.config)

    def summary(self, store: ExperienceStore, info: StudyInfo) -> dict[str, Any]:
        return load(self.summariser)(store, self.read_plan(info))  # type: ignore[no-any-return]

    def write_report(self, store: ExperienceStore, summary: dict[str, Any], out: Path, where: Where) -> dict[str, Any]:
        load(self.builder)(summary, out)
        return summary

    def tables(self, summary: dict[str, Any]) -> list[Table]:
        return [Table(self.title.format(**summary), load(self.columns), load(self.rows)(summary))]


def kind_of(name: str) -> StudyKind:
    """The registered kind ``name``, built (the registry's one-line error when unknown)."""
    from delibctl.registry import STUDY_KINDS

    return STUDY_KINDS.load(name)()  # type: ignore[no-any-return]


def write_report(store: ExperienceStore, subjects: Sequence[Any], out: Path,
                 where: Where | None = None) -> dict[str, Any]:
    """``delibctl report``'s folder ``out`` of one subject (experiments/subjects.py's
    ``Subject``: its kind's report) or of several side by side (the comparison); returns its
    summary (the comparison's, for several)."""
    from delibctl.experiments import subjects as sj

    if len(subjects) > 1:
        comparison = sj.compare(store, subjects)
        load("delibctl.report.subjects:build_comparison_report")(comparison, out)
        return comparison
    return kind_of(subjects[0].kind).report(store, store.get_study(subjects[0].name), out, where or Where())
