"""What an experience store promises its callers (after Optuna's ``BaseStorage`` and MLflow's
``AbstractStore``): the methods experiments, reports, the CLI and the Python API use.

A store is opened from a URL by :func:`delibctl.store.open_store`, which picks the
implementation by the URL's scheme; today :class:`delibctl.store.sqlstore.Store` (SQLAlchemy)
serves both ``sqlite`` and ``postgresql+psycopg``. Every method is one transaction: it either
happens whole or not at all. Every database problem (busy, read-only, full, corrupt, a
constraint refused) is raised as a one-line :class:`~delibctl.store.errors.StoreError`; so is
every named thing that is not there, unless the method says it returns None.

The one-learner rule: a profile set has at most one *live* learning run (status 'running',
heartbeat younger than :attr:`ExperienceStore.stale_after_s`); a second learner, a reset and
an import are refused while one learns into the set, and the check and the write that follows
it are one atomic step (see docs/store.md).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, Self

# Only records: the promise depends on no implementation module (which import it back).
from delibctl.store.records import MergeReport, RunInfo, StudyInfo, TrialRow

if TYPE_CHECKING:
    import numpy as np

    from delibctl.coordination.profiles import ProfileTable
    from delibctl.coordination.provenance import Provenance
    from delibctl.deliberation.knowledge import Knowledge
    from delibctl.trial import TrialResult

__all__ = ["ExperienceStore", "MergeReport", "RunInfo", "StudyInfo", "TrialRow"]


class ExperienceStore(Protocol):
    """The experience store: studies, runs, trials and samples, profile sets, knowledge."""

    url: str
    path: Path | None  # the SQLite file, or None (memory, or a server database)
    stale_after_s: float  # seconds without a heartbeat after which a running run is dead
    retry_s: float  # seconds a call retries a lost connection or a busy database (0: off; store/retry.py)

    # ----------------------------------------------------------------- lifecycle

    def close(self) -> None:
        """Give back every connection; the store is not used after."""

    def __enter__(self) -> Self: ...

    def __exit__(self, *_exc: object) -> None: ...

    @property
    def revision(self) -> str | None:
        """The schema revision the database records."""

    def sqlite_settings(self) -> dict[str, object]:
        """SQLite's connection settings (journal mode, busy timeout, ...); {} on other databases."""

    # ----------------------------------------------------------------- studies

    def create_study(self, *, name: str, config: Mapping[str, Any], seed: int, kind: str = "batch",
                     parent: str | None = None) -> int:
        """A new study row (a batch, a study, a group, ...); returns its id. ``kind``: what it
        is (a registered study kind, or a batch's kind); ``parent``: the row it belongs to.
        StoreError: the name is taken, the parent unknown, the config not JSON, or the seed
        does not fit in 64 bits."""

    def find_study(self, name: str) -> StudyInfo | None:
        """The study of that name, or None."""

    def get_study(self, name: str) -> StudyInfo:
        """The study of that name; StoreError if there is none."""

    def set_study_status(self, name: str, status: str) -> None:
        """Set the study's status (no study of that name: nothing happens); the rows above it
        follow (delibctl/store/statuses.py)."""

    def list_studies(self, *, kind: str | None = None, parent: str | None = None,
                     top: bool = False) -> list[StudyInfo]:
        """The study rows, oldest first: every one, or those of ``kind``, those whose recorded
        parent is ``parent``, or (``top``) those that belong to no other row."""

    # ----------------------------------------------------------------- bookkeeping (issue 28)

    def rename_study(self, name: str, new: str) -> None:
        """Rename a row (not a part, no parts, no live run) and its runs. StoreError otherwise,
        or when ``new`` is taken."""

    def delete_studies(self, names: Sequence[str], *, with_profiles: bool = False) -> dict[str, list[str]]:
        """Delete the rows with their parts and runs (not a part alone, no live run); the sets
        their runs learnt into only ``with_profiles`` (refused without it, and refused while a
        run not deleted learnt into one); returns the names deleted by table."""

    def archive_study(self, name: str, archived: bool = True) -> None:
        """Mark the row archived (hidden from the default lists) or not; not a part alone."""

    def tag_study(self, name: str, add: Mapping[str, str | None] = {}, remove: Sequence[str] = ()) -> None:
        """Set tags (key -> value, None: a word) and drop the keys ``remove`` (StoreError: not there)."""

    def note_study(self, name: str, note: str | None) -> None:
        """Set or (None) remove the row's note; StudyInfo.note reads it."""

    # ----------------------------------------------------------------- runs

    def create_run(
        self,
        *,
        name: str,
        kind: str,
        selector: str,
        process: str | None,
        profile_set: str | None,
        learn: bool,
        config: Mapping[str, Any],
        seed: int,
        run_index: int,
        trials_planned: int,
        study: str | None = None,
        provenance: Mapping[str, Any] | None = None,
    ) -> int:
        """A new run, status 'running', heartbeat now; returns its id. ``provenance``: where it
        runs (records.PROVENANCE_KEYS; gathered by the caller, stored as given, read back as
        RunInfo.provenance). StoreError: an empty or taken name, an unknown ``study``, or
        (``learn``) a live run already learning into ``profile_set`` (checked atomically with
        the insert). The run's batch, and what that belongs to, become 'running' (statuses.py)."""

    def get_run(self, name_or_id: str | int) -> RunInfo:
        """The run of that name, else (a number) of that id; StoreError if there is none."""

    def find_run(self, name: str) -> RunInfo | None:
        """The run of that name, or None."""

    def list_runs(
        self, *, kind: str | None = None, study: str | None = None, status: str | None = None, parts: bool = False
    ) -> list[RunInfo]:
        """Every run, oldest first, optionally of one kind, status or batch (``parts``: and the
        batches ``<study>:...`` of a study)."""

    def set_run_status(self, run_id: int, status: str) -> None:
        """Set the run's status (ValueError: not one of RUN_STATUSES). StoreError: no such run,
        or (back to 'running') a learning run whose set another live run has taken."""

    def heartbeat(self, run_id: int) -> None:
        """Say the run is alive; StoreError if there is no such run."""

    def mark_stale_runs(self, max_age_s: float) -> list[str]:
        """Running runs not heard from for ``max_age_s`` become 'interrupted', their batches
        and what those belong to follow, and so does a row said running with nothing running in
        it and nothing heard of it for ``max_age_s``; returns the runs' names."""

    def done_trial_indices(self, run_id: int) -> set[int]:
        """The trial indices the run has stored."""

    def has_snapshot(self, run_id: int, trials_done: int) -> bool:
        """Whether the run stored a profile snapshot after ``trials_done`` trials."""

    # ----------------------------------------------------------------- the one-learner rule

    def check_no_other_learner(self, profile_set: str, batch: str) -> None:
        """StoreError while a live run of another batch than ``batch`` learns into the set."""

    def check_not_learnt_into(self, profile_set: str, action: str) -> None:
        """StoreError ("cannot <action> ...") while a live run learns into the set."""

    # ----------------------------------------------------------------- trials and samples

    def save_trials(
        self,
        run_id: int,
        batch: Sequence[tuple[int, TrialResult]],
        profile_set: str | None,
        profiles: ProfileTable | None,
        alpha: float | None,
    ) -> None:
        """Store the trials with their samples and (if given) the set's learnt profiles, all or
        nothing. StoreError: no such run, a trial index stored already or given twice, a NaN or
        infinite number. ValueError: ``profiles`` without ``profile_set``."""

    def copy_trials(
        self,
        source_run_id: int,
        run_id: int,
        indices: Sequence[int],
        profile_set: str | None,
        profiles: ProfileTable | None,
        alpha: float | None,
    ) -> ProfileTable | None:
        """Store trials ``indices`` of run ``source_run_id`` (with their samples) as trials of
        ``run_id``, all or nothing; with ``profiles`` (the set before them) also the set as its
        samples leave it, learnt at ``alpha`` (returned). StoreError: no such run, a trial the
        source lacks or the target has already."""

    def reference_trials(self, source_run_id: int, run_id: int, profile_set: str | None,
                         profiles: ProfileTable | None, alpha: float | None,
                         snapshots: Sequence[tuple[str, int]] = ()) -> ProfileTable | None:
        """Make run ``run_id`` (no trials of its own) read every trial of the completed run
        ``source_run_id`` rather than store copies (revision 0011); with ``profiles`` (the set
        before the run) what copy_trials of all of them would learn, snapshots ``(label, trials
        done)`` taken on the way, stored and returned. One transaction. StoreError: no such run,
        a source not completed, a run with trials or a source of its own."""

    def trials_for_runs(self, run_ids: Iterable[int]) -> list[TrialRow]:
        """The runs' trials in (run, trial index) order."""

    def samples_for_runs(self, run_ids: Iterable[int], *, acted_only: bool = False,
                         features: bool = False) -> np.ndarray:
        """The runs' samples as a numpy structured array in (run, trial, cycle) order: run_id,
        trial_index, cycle, problem_class, process, budget_ms, error, acted, modelled_ms,
        propensity (NaN where not recorded); with ``features`` also ``features`` (objects: the
        percept's raw features, a tuple of floats, None where not recorded: revision 0010)."""

    def batch_summary(self, study: str) -> dict[str, Any]:
        """Per run of the batch: trials, interceptions, goals and modelled time."""

    def trial_rows(self, study: str) -> list[tuple[int, int, int, str, float, bool | None, bool | None, bool | None]]:
        """(run index, trial index, seed, outcome, modelled ms, touched, goal bound, reachable)
        of every trial of a batch; the last three None for trials stored before revision 0004."""

    def train_samples(self, study: str) -> list[tuple[int, int, str, float, float]]:
        """(trial index, class, process, budget, error) of a training batch, in learning order."""

    def choice_counts(self, study: str) -> list[tuple[int, str, float, int]]:
        """How often each (class, process, budget) acted in a batch's runs."""

    def stored_results(self) -> dict[str, list[tuple[Any, ...]]]:
        """Every result row by table, as :mod:`delibctl.store.fingerprint` defines them."""

    def merge_from(self, source: ExperienceStore, *, prefix: str = "") -> MergeReport:
        """Copy every study of ``source`` (opened read-only by :func:`delibctl.store.mergesource.open_source`)
        with what it refers to, in one transaction; ``prefix`` goes in front of every copied
        name. Studies already here with identical content are skipped. StoreError
        (:class:`~delibctl.store.mergeplan.MergeRefused`), nothing written: a name clash, a set
        a live run here learns into, a source still being written."""

    # ----------------------------------------------------------------- profile sets

    def ensure_profile_set(self, name: str, provenance: Provenance | None = None, *, learning: bool = False) -> int:
        """The set's id, creating it (recording ``provenance``) if missing; never two sets of
        one name. StoreError if the set's recorded provenance differs from ``provenance`` in a
        way the use cannot accept (coordination.provenance.difference); a ``learning`` use
        records the fields the set had not recorded."""

    def profile_provenance(self, name: str) -> Provenance:
        """What the set records it was learnt under (fields None: not recorded). StoreError: no such set."""

    def require_profile_set(self, name: str) -> None:
        """StoreError (naming the sets there are) if the store has no set of that name."""

    def profile_set_names(self) -> list[tuple[str, int, int]]:
        """(name, entries, samples learnt) of every profile set, by name."""

    def load_profiles(self, name: str) -> ProfileTable:
        """The set's profiles; StoreError if there is no such set."""

    def reset_profiles(self, name: str) -> None:
        """Forget what the set learnt (runs and samples stay). StoreError: no such set, or a
        live run learns into it."""

    def replace_profiles(self, name: str, profiles: ProfileTable, provenance: Provenance | None = None) -> None:
        """Make the set's entries exactly ``profiles`` (an import; the set is created if
        missing), recording ``provenance`` as the set's (replacing what it recorded).
        StoreError: a live run learns into it, or a profile is NaN or negative."""

    def snapshot_profiles(
        self, name: str, label: str, run_id: int | None, trials_done: int, profiles: ProfileTable
    ) -> int:
        """Keep a copy of the set after ``trials_done`` trials; returns its id. StoreError: no such set."""

    def load_snapshots(self, name: str) -> list[tuple[str, int, ProfileTable]]:
        """(label, trials done, profiles) of every snapshot of the set, in the order taken."""

    def snapshot_map(self, profile_set: str) -> dict[tuple[str, int], ProfileTable]:
        """(training run's process, trials done) -> the set's profiles at that checkpoint."""

    # ----------------------------------------------------------------- knowledge

    def save_knowledge(self, knowledge: Knowledge) -> str:
        """Store a knowledge base once (by the sha256 of its JSON); returns that digest."""

    def load_knowledge(self, seed: int, *, digest: str | None = None) -> Knowledge | None:
        """The newest knowledge of that seed (or of that digest), or None. StoreError: unreadable."""
