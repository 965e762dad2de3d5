"""Row helpers of the SQL store: values to rows and back, checked on the way in."""

from __future__ import annotations

import json
import math
import re
import shlex
from collections.abc import Callable, Mapping, Sequence
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import delete, func, insert, select, update
from sqlalchemy import exc as sa_exc
from sqlalchemy.orm import Session

from delibctl.coordination.profiles import ProfileTable
from delibctl.coordination.provenance import Provenance, difference
from delibctl.parsing import did_you_mean
from delibctl.store.errors import StoreError
from delibctl.store.models import (
    Profile,
    ProfileSet,
    ProfileSnapshot,
    Run,
    Sample,
    SnapshotEntry,
    Study,
    table_of,
)
from delibctl.store.records import RunInfo
from delibctl.trial import TrialResult

INT64 = (-(2**63), 2**63 - 1)


def utc_now() -> datetime:
    return datetime.now(UTC).replace(tzinfo=None)  # stored naive, always UTC


# When a run last said it was alive: its heartbeat, or for a run from before heartbeats
# existed (revision 0001) its last update.
LAST_HEARD = func.coalesce(Run.heartbeat_at, Run.updated_at)


def stale_cutoff(max_age_s: float) -> datetime:
    """Runs last heard from before this are taken as dead."""
    try:
        return utc_now() - timedelta(seconds=max_age_s)
    except OverflowError:  # older than any datetime: nothing can be that stale
        return datetime.min


def _aware(t: datetime | None) -> datetime | None:
    return None if t is None else t.replace(tzinfo=UTC)


def fit_int64(value: int, what: str) -> int:
    if not INT64[0] <= value <= INT64[1]:
        raise StoreError(f"{what} {value} does not fit in a signed 64-bit integer")
    return value


def config_to_json(config: Mapping[str, Any]) -> str:
    try:
        return json.dumps(config, allow_nan=False)  # floats as repr: exact round trip
    except (TypeError, ValueError) as exc:
        raise StoreError(f"cannot store the configuration as JSON ({exc})") from None


def check_finite(index: int, r: TrialResult) -> None:
    """Refuse a trial with a NaN or infinite number (NaN would be stored as NULL, inf as inf).

    One sum first (any NaN or inf makes it non-finite), the field by field search only then.
    """
    total = r.duration_s + r.modelled_ms + sum(x.error + x.budget_ms + x.modelled_ms + x.wall_ms for x in r.samples)
    if math.isfinite(total):
        return
    fields = [("duration_s", r.duration_s), ("modelled_ms", r.modelled_ms)] + [
        (f"sample {k} {name}", getattr(x, name))
        for k, x in enumerate(r.samples)
        for name in ("error", "budget_ms", "modelled_ms", "wall_ms")
    ]
    for name, value in fields:
        if not math.isfinite(value):
            raise StoreError(f"trial {index}: {name} is {value!r}: refusing to store a NaN or infinite number")


def features_encoder() -> Callable[[tuple[float, ...] | None], str | None]:
    """A sample's raw features as the text of its ``features_json`` (revision 0010): a JSON list
    (inf as ``Infinity``, which Python's json reads back). The samples of one cycle share one
    tuple, so the last one's text is kept and reused: one encoding per cycle, not per sample."""
    last: list[Any] = [None, None]

    def encode(features: tuple[float, ...] | None) -> str | None:
        if features is None:
            return None
        if features is not last[0]:
            last[0], last[1] = features, json.dumps(features)
        return str(last[1])

    return encode


def features_decoder() -> Callable[[str | None], tuple[float, ...] | None]:
    """``features_json`` back to a tuple of floats (None: not recorded); equal texts decode once."""
    cache: dict[str, tuple[float, ...]] = {}

    def decode(text: str | None) -> tuple[float, ...] | None:
        if text is None:
            return None
        got = cache.get(text)
        if got is None:
            got = cache[text] = tuple(float(v) for v in json.loads(text))
        return got

    return decode


def trial_row(run_id: int, index: int, r: TrialResult) -> dict[str, Any]:
    return {
        "run_id": run_id,
        "trial_index": index,
        "seed": fit_int64(r.seed, "trial seed"),
        "outcome": r.outcome,
        "duration_s": r.duration_s,
        "steps": r.steps,
        "extra_steps": r.extra_steps,
        "modelled_ms": r.modelled_ms,
        "cycles": len(r.cycles),
        "touched": r.touched,
        "goal_bound": r.goal_bound,
        "reachable": r.reachable,
    }


def profile_table_rows(profiles: ProfileTable) -> list[dict[str, Any]]:
    rows = []
    for (c, d, t), p in profiles:
        # NaN would be stored as NULL and inf is no expected error: neither is a profile.
        if not math.isfinite(p.q) or p.count < 0:
            raise StoreError(f"cannot store profile ({c}, {d}, {t:g} ms): q={p.q!r}, count={p.count}")
        # (sqlite3 would raise a bare OverflowError beyond 64 bits; PostgreSQL's INTEGER is 32.)
        count = fit_int64(p.count, f"the count of profile ({c}, {d}, {t:g} ms)")
        rows.append({"problem_class": c, "process": d, "budget_ms": t, "q": p.q, "count": count})
    return rows


def profile_set_id(s: Session, name: str) -> int:
    set_id = s.scalar(select(ProfileSet.id).where(ProfileSet.name == name))
    if set_id is None:
        raise no_profile_set(name, list(s.scalars(select(ProfileSet.name).order_by(ProfileSet.name))))
    return set_id


_PLAIN_NAME = re.compile(r"[\w.:@+-]+")
_SETS_SHOWN = 10


def no_profile_set(name: str, have: Sequence[str]) -> StoreError:
    """The one message for a profile set that is not there: the sets there are, and how to
    make this one (every command that needs a set says the same)."""
    shown = [n if _PLAIN_NAME.fullmatch(n) else repr(n) for n in have[:_SETS_SHOWN]]
    if len(have) > _SETS_SHOWN:
        shown.append(f"and {len(have) - _SETS_SHOWN} more (`delibctl profiles list`)")
    where = f"sets in this store: {', '.join(shown)}" if have else "this store has no profile sets yet"
    return StoreError(
        f"no profile set named {name!r}{did_you_mean(name, have)} "
        f"({where}; train one with `delibctl train --profiles {shlex.quote(name)}`)"
    )


def ensure_set(s: Session, name: str, alpha: float | None) -> int:
    """The set's id, creating it if missing; its ``updated_at`` (and an unknown alpha) set."""
    return ensure_set_with(s, name, Provenance(alpha=alpha), learning=alpha is not None)


def ensure_set_with(s: Session, name: str, wanted: Provenance, *, learning: bool) -> int:
    """The set's id, creating it (recording ``wanted``) if missing, else checking ``wanted``
    against what it records (StoreError naming the difference) and, when ``learning``,
    recording the fields it had not; its ``updated_at`` set.

    Two transactions creating one set at once never make two: the name is unique
    (models.ProfileSet), and the one whose insert is refused reads the other's row instead.
    (On SQLite ``BEGIN IMMEDIATE`` serialises writers, so the refusal cannot happen there.)
    """
    query = select(ProfileSet.id, ProfileSet.layout_json, ProfileSet.knowledge_digest, ProfileSet.alpha).where(
        ProfileSet.name == name
    )
    row = s.execute(query).first()
    t = utc_now()
    if row is None:
        ps = ProfileSet(name=name, alpha=wanted.alpha, layout_json=wanted.layout_json(),
                        knowledge_digest=wanted.knowledge, created_at=t, updated_at=t)
        try:
            with s.begin_nested():  # a savepoint: a refused insert leaves the transaction usable
                s.add(ps)
                s.flush()
            return ps.id
        except sa_exc.IntegrityError:
            row = s.execute(query).first()
            if row is None:
                raise
    set_id, layout_json, knowledge, alpha = row
    stored = stored_provenance(layout_json, knowledge, alpha)
    why = difference(stored, wanted, learning=learning)
    if why is not None:
        raise StoreError(
            f"profile set {name!r} was {why}: use another set (--profiles NAME) or the settings it was learnt under"
        )
    values: dict[str, Any] = {"updated_at": t}
    if learning:  # a set imported without provenance records what it is first learnt under
        filled = stored.filled(wanted)
        if filled != stored:
            values.update(layout_json=filled.layout_json(), knowledge_digest=filled.knowledge, alpha=filled.alpha)
    s.execute(update(ProfileSet).where(ProfileSet.id == set_id).values(**values))
    return set_id


def stored_provenance(layout_json: str | None, knowledge: str | None, alpha: float | None) -> Provenance:
    try:
        layout = Provenance.parse_layout(layout_json)
    except ValueError:
        raise StoreError("a profile set's recorded class layout is unreadable (run `delibctl db check`)") from None
    return Provenance(layout, knowledge, alpha)


def replace_entries(s: Session, set_id: int, rows: list[dict[str, Any]]) -> None:
    # Delete-and-insert in the caller's transaction: the stored set equals the table exactly,
    # in any dialect, and at most 72 classes x 7 arms = 504 rows it costs next to nothing.
    s.execute(delete(Profile).where(Profile.set_id == set_id))
    if rows:
        s.execute(insert(table_of(Profile)), [{"set_id": set_id, **r} for r in rows])


def mark_start(s: Session, set_id: int, label: str, rows: list[dict[str, Any]]) -> None:
    """Record that the set starts afresh here (a reset, or an import of ``rows``).

    A *start marker* is a snapshot with no run and a negative ``trials_done``: ``-1 - w``, where
    ``w`` is the highest sample id stored at that moment, so the set's entries from then on must
    be ``rows`` plus a replay of the samples after ``w`` of the runs that learn into it (checked
    by `db check`, delibctl/store/check.py). Markers are left out of :meth:`Store.load_snapshots`
    and of the reports (they belong to no run).
    """
    watermark = s.scalar(select(func.max(Sample.id))) or 0
    snap = ProfileSnapshot(set_id=set_id, run_id=None, label=label, trials_done=-1 - watermark, created_at=utc_now())
    s.add(snap)
    s.flush()
    if rows:
        s.execute(insert(table_of(SnapshotEntry)), [{"snapshot_id": snap.id, **r} for r in rows])


def run_info(run: Run, study: str | None, done: int, hits: int) -> RunInfo:
    created = _aware(run.created_at)
    updated = _aware(run.updated_at)
    assert created is not None and updated is not None
    return RunInfo(
        id=run.id,
        name=run.name,
        study=study,
        kind=run.kind,
        selector=run.selector,
        process=run.process,
        profile_set=run.profile_set,
        learn=run.learn,
        config_json=run.config_json,
        seed=run.seed,
        run_index=run.run_index,
        trials_planned=run.trials_planned,
        package_version=run.package_version,
        status=run.status,
        created_at=created,
        updated_at=updated,
        heartbeat_at=_aware(run.heartbeat_at),
        trials_done=int(done),
        interceptions=int(hits),
        provenance_json=run.provenance_json,
        source_run_id=run.source_run_id,
    )


def id_named(s: Session, model: type[Run | Study], name: str) -> int | None:
    """The id of the run or study called ``name``, None if there is none."""
    return s.scalar(select(model.id).where(model.name == name))


def owning_study_id(s: Session, name: str | None, missing: str) -> int | None:
    """The id of the study a new row belongs to (None: no study), StoreError(``missing``) if
    there is no study of that name."""
    if name is None:
        return None
    study_id = id_named(s, Study, name)
    if study_id is None:
        raise StoreError(missing)
    return study_id
