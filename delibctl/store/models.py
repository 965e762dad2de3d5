"""The database schema as SQLAlchemy 2 typed ORM classes (the migrations build exactly this).

Floats are ``Double`` (SQLite REAL, an 8-byte IEEE double), so every finite value and +-inf
round-trips bit for bit; the one exception is SQLite itself storing -0.0 as 0.0 (equal under
``==``). Times are naive UTC datetimes: SQLite has no time zone type and ISO strings of one zone
compare correctly as text, which the stale-run check relies on. Constraint names follow a fixed
convention so migrations (batch mode on SQLite) can address them.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import (
    BigInteger,
    Boolean,
    CheckConstraint,
    DateTime,
    Double,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Table,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

NAMING = {
    "ix": "ix_%(table_name)s_%(column_0_N_name)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

RUN_STATUSES = ("running", "completed", "interrupted", "failed")
STUDY_STATUSES = RUN_STATUSES


def _in(column: str, values: tuple[str, ...]) -> str:
    return f"{column} IN ({', '.join(repr(v) for v in values)})"


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)


class Study(Base):
    """A named group of runs (issue 4): one configuration and seed, many runs."""

    __tablename__ = "studies"
    __table_args__ = (
        CheckConstraint(_in("status", STUDY_STATUSES), name="status"),
        Index("ix_studies_parent_id", "parent_id"),  # revision 0008: a study's parts are read by parent
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    config_json: Mapped[str] = mapped_column(Text)
    seed: Mapped[int] = mapped_column(BigInteger)
    status: Mapped[str] = mapped_column(String(20))
    created_at: Mapped[datetime] = mapped_column(DateTime)
    updated_at: Mapped[datetime] = mapped_column(DateTime)
    # Revision 0008 (issue 27): what the row is (a registered study kind) and what it belongs to.
    kind: Mapped[str | None] = mapped_column(String(40))
    parent_id: Mapped[int | None] = mapped_column(ForeignKey("studies.id", name="fk_studies_parent_id"))
    # Revision 0009 (issue 28): what a researcher wrote of it (tags as a JSON object, a note) and
    # when it was archived (NULL: shown in the default lists).
    tags_json: Mapped[str | None] = mapped_column(Text)
    note: Mapped[str | None] = mapped_column(Text)
    archived_at: Mapped[datetime | None] = mapped_column(DateTime)


class Run(Base):
    __tablename__ = "runs"
    __table_args__ = (
        CheckConstraint(_in("status", RUN_STATUSES), name="status"),
        # Revision 0003: study queries (reports, summaries) start from a study's runs.
        Index("ix_runs_study_id", "study_id"),
        Index("ix_runs_source_run_id", "source_run_id"),  # revision 0011: a source's readers
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    study_id: Mapped[int | None] = mapped_column(ForeignKey("studies.id", ondelete="SET NULL"))
    kind: Mapped[str] = mapped_column(String(40))  # train | evaluate | simulate | ... (open set)
    selector: Mapped[str] = mapped_column(String(40))
    process: Mapped[str | None] = mapped_column(String(40))
    # A name, not a foreign key: a run keeps saying which set it trained even after a reset.
    profile_set: Mapped[str | None] = mapped_column(String(200))
    learn: Mapped[bool] = mapped_column(Boolean)
    config_json: Mapped[str] = mapped_column(Text)  # Config.to_dict() incl. its seed
    seed: Mapped[int] = mapped_column(BigInteger)
    run_index: Mapped[int] = mapped_column(Integer)  # index inside a study / evaluate batch
    trials_planned: Mapped[int] = mapped_column(Integer)
    package_version: Mapped[str] = mapped_column(String(40))
    status: Mapped[str] = mapped_column(String(20))
    created_at: Mapped[datetime] = mapped_column(DateTime)
    updated_at: Mapped[datetime] = mapped_column(DateTime)
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime)  # revision 0002
    # Revision 0009: where the run ran (source commit, library versions, host) as JSON; NULL:
    # not recorded. Never part of `db fingerprint`, which must be equal across hosts and commits.
    provenance_json: Mapped[str | None] = mapped_column(Text)
    # Revision 0011 (issue 30): the run whose trial rows this run reads (a reused robustness run
    # holds none of its own); NULL: its own. Read through store/reuse.py's ROWS_OF, never directly.
    source_run_id: Mapped[int | None] = mapped_column(ForeignKey("runs.id", name="fk_runs_source_run_id"))


class Trial(Base):
    __tablename__ = "trials"
    __table_args__ = (
        UniqueConstraint("run_id", "trial_index"),
        # Revision 0007: `runs list` counts each run's trials and interceptions from the index alone.
        Index("ix_trials_run_id_outcome", "run_id", "outcome"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    trial_index: Mapped[int] = mapped_column(Integer)
    seed: Mapped[int] = mapped_column(BigInteger)  # seeding.trial_seed: below 2**63
    outcome: Mapped[str] = mapped_column(String(20))
    duration_s: Mapped[float] = mapped_column(Double)
    steps: Mapped[int] = mapped_column(Integer)
    extra_steps: Mapped[int] = mapped_column(Integer)
    modelled_ms: Mapped[float] = mapped_column(Double)
    cycles: Mapped[int] = mapped_column(Integer)  # how many cycles (the records are not kept)
    # Revision 0004 (NULL on trials stored before it: not recorded, never guessed): the ball
    # touched the goalie; with no goalie it would have entered the goal; the reachability
    # ceiling does not prove it out of reach (False: no admissible goalie motion could have
    # touched it before the trial ended).
    touched: Mapped[bool | None] = mapped_column(Boolean)
    goal_bound: Mapped[bool | None] = mapped_column(Boolean)
    reachable: Mapped[bool | None] = mapped_column(Boolean)


class Sample(Base):
    __tablename__ = "samples"
    __table_args__ = (
        Index("ix_samples_trial_id", "trial_id"),
        # Revision 0002: the profile-rebuilding and report queries filter on the arm.
        Index("ix_samples_problem_class_process_budget_ms", "problem_class", "process", "budget_ms"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"))
    cycle: Mapped[int] = mapped_column(Integer)
    problem_class: Mapped[int] = mapped_column(Integer)
    process: Mapped[str] = mapped_column(String(40))
    budget_ms: Mapped[float] = mapped_column(Double)
    error: Mapped[float] = mapped_column(Double)
    reward: Mapped[float] = mapped_column(Double)  # -error, kept so SQL can aggregate it directly
    modelled_ms: Mapped[float] = mapped_column(Double)
    wall_ms: Mapped[float] = mapped_column(Double)
    exploration: Mapped[bool] = mapped_column(Boolean)
    acted: Mapped[bool] = mapped_column(Boolean)
    # Revision 0006: the probability the selector chose this arm (acting samples; NULL for an
    # arm scored without acting, and for samples stored before the revision: not recorded).
    propensity: Mapped[float | None] = mapped_column(Double)
    # Revision 0010 (issue 29): the percept's raw measurements behind the class, a JSON list in
    # the run's perception.features order (inf as Infinity: the arrival feature's "never");
    # NULL for samples stored before the revision: not recorded. Not among what db fingerprint digests.
    features_json: Mapped[str | None] = mapped_column(Text)


class ProfileSet(Base):
    __tablename__ = "profile_sets"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    created_at: Mapped[datetime] = mapped_column(DateTime)
    updated_at: Mapped[datetime] = mapped_column(DateTime)
    alpha: Mapped[float | None] = mapped_column(Double)  # unknown for an imported set
    # Provenance (revision 0005, coordination.provenance): the class layout's JSON and the
    # knowledge digest the set was learnt under; NULL where it was never recorded.
    layout_json: Mapped[str | None] = mapped_column(Text)
    knowledge_digest: Mapped[str | None] = mapped_column(String(64))


class Profile(Base):
    __tablename__ = "profiles"
    __table_args__ = (UniqueConstraint("set_id", "problem_class", "process", "budget_ms"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    set_id: Mapped[int] = mapped_column(ForeignKey("profile_sets.id", ondelete="CASCADE"))
    problem_class: Mapped[int] = mapped_column(Integer)
    process: Mapped[str] = mapped_column(String(40))
    budget_ms: Mapped[float] = mapped_column(Double)
    q: Mapped[float] = mapped_column(Double)
    count: Mapped[int] = mapped_column(Integer)


class ProfileSnapshot(Base):
    """A profile set as it stood after ``trials_done`` trials (Figure 10's checkpoints)."""

    __tablename__ = "profile_snapshots"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    set_id: Mapped[int] = mapped_column(ForeignKey("profile_sets.id", ondelete="CASCADE"))
    run_id: Mapped[int | None] = mapped_column(ForeignKey("runs.id", ondelete="SET NULL"))
    label: Mapped[str] = mapped_column(String(200))
    trials_done: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(DateTime)


class SnapshotEntry(Base):
    __tablename__ = "snapshot_entries"

    snapshot_id: Mapped[int] = mapped_column(
        ForeignKey("profile_snapshots.id", ondelete="CASCADE"), primary_key=True
    )
    problem_class: Mapped[int] = mapped_column(Integer, primary_key=True)
    process: Mapped[str] = mapped_column(String(40), primary_key=True)
    budget_ms: Mapped[float] = mapped_column(Double, primary_key=True)
    q: Mapped[float] = mapped_column(Double)
    count: Mapped[int] = mapped_column(Integer)


class KnowledgeRow(Base):
    """A knowledge base (deliberation.knowledge.Knowledge) as its canonical JSON."""

    __tablename__ = "knowledge"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    seed: Mapped[int] = mapped_column(BigInteger, index=True)
    digest: Mapped[str] = mapped_column(String(64), unique=True)  # sha256 hex of json
    json: Mapped[str] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(DateTime)


metadata = Base.metadata


def table_of(model: type[Base]) -> Table:
    """A mapped class's Table, for Core statements (``insert``, bulk ``executemany``).

    SQLAlchemy types ``Model.__table__`` as a ``FromClause`` (a declarative class may map a join
    or a select); every class here maps one Table, which this checks once.
    """
    table = model.__table__
    assert isinstance(table, Table), f"{model.__name__} maps {type(table).__name__}, not a Table"
    return table
