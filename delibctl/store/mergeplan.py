"""What ``delibctl db merge`` copies, skips and refuses: pure decisions, no database.

The merge copies every study of a source store (train, evaluate and validate batches, the
batches of reproduce studies, replicate groups) with its runs, trials and samples, and the
profile sets those studies refer to. This module decides, from digests of the source's and the
target's content (computed by :mod:`delibctl.store.merge`), which studies are new, which are
already there (skipped: that is what makes a second merge add nothing), and which clash; and
how every name is renamed under ``--prefix``. Keeping it free of I/O keeps the rules testable
and in one place.

Every name a study's rows carry derives from the study's own name by appending to it
(``S/NN-selector`` runs, ``S:exp1`` and ``S:exp2:<selector>`` parts, ``S-rK`` replicates,
``S~variant`` robustness variants, ``<run>@N`` snapshot labels), and a profile set's name is
free text; so "prefix every name" keeps every derivation intact: ``report --study PS`` finds
``PS:exp1`` and the profile set ``PS`` exactly as ``report --study S`` found ``S:exp1`` and
``S`` in the source.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from delibctl.store.errors import StoreError

# The study formats whose config_json names other rows (and so is rewritten under --prefix):
# a batch names its profile set, a replicate group its member studies.
BATCH_FORMAT = "delibctl-batch/1"
GROUP_FORMAT = "delibctl-replicates/1"
STUDY_FORMAT = "delibctl-study/1"


class MergeRefused(StoreError):
    """The merge would clash or break an invariant: said in one line, nothing written."""


@dataclass(frozen=True, slots=True)
class Rename:
    """The names a merge gives copied rows: the source's, with ``prefix`` in front."""

    prefix: str = ""

    def name(self, name: str) -> str:
        return self.prefix + name

    def optional(self, name: str | None) -> str | None:
        return None if name is None else self.prefix + name

    def study_config(self, study: str, config_json: str) -> str:
        """A study's config with the names it holds renamed (verbatim without a prefix)."""
        if not self.prefix:
            return config_json
        data = _parse(study, config_json)
        fmt = data.get("format")
        if fmt == STUDY_FORMAT:
            return config_json  # a study's own row names nothing (its parent is a column)
        if fmt == BATCH_FORMAT:
            data["profile_set"] = self.optional(data.get("profile_set"))
        elif fmt == GROUP_FORMAT:
            data["members"] = [{**m, "study": self.name(m["study"])} for m in data.get("members", [])]
        else:
            # A format this delibctl does not know may hold names we cannot find: copying it
            # under a prefix could leave it pointing at the source's names.
            raise MergeRefused(
                f"study {study!r} has a config format this delibctl cannot rename ({fmt!r}): merge without --prefix"
            )
        return json.dumps(data, allow_nan=False)  # as the store writes configs (rows.config_to_json)

    def run_config(self, run: str, config_json: str) -> str:
        """A run's config (its batch's ``to_dict``) with its profile set renamed."""
        if not self.prefix:
            return config_json
        data = _parse(run, config_json)
        if "profile_set" in data:
            data["profile_set"] = self.optional(data["profile_set"])
        return json.dumps(data, allow_nan=False)

    def label(self, label: str, trials_done: int) -> str:
        """A snapshot's label: ``<run>@N`` carries its run's name; a start marker's
        ``(reset)``/``(import)`` (negative ``trials_done``) names nothing."""
        return label if trials_done < 0 else self.prefix + label


def _parse(what: str, config_json: str) -> dict[str, Any]:
    try:
        data = json.loads(config_json)
    except ValueError:
        data = None
    if not isinstance(data, dict):
        raise MergeRefused(f"{what!r}: its stored config is not a JSON object; cannot rename it")
    return data


@dataclass(frozen=True, slots=True)
class StudyFacts:
    """A source study as the plan sees it, every name already renamed."""

    name: str
    digest: str  # of its content: config, seed, status, runs, trials, samples (merge.study_digest)
    runs: tuple[str, ...]
    reads: tuple[str, ...]  # profile sets its runs use without learning
    learns: tuple[str, ...]  # profile sets its runs learn into


@dataclass(frozen=True, slots=True)
class SetFacts:
    """A profile set the source's studies refer to (renamed), and its content digest."""

    name: str
    digest: str  # alpha, entries, snapshots and start markers (merge.set_digest)


@dataclass(frozen=True, slots=True)
class TargetFacts:
    """What the target holds under the names the merge would use."""

    studies: Mapping[str, str]  # study name -> content digest
    runs: Mapping[str, str | None]  # run name -> its study's name
    sets: Mapping[str, str]  # profile set name -> content digest
    live: Mapping[str, str] = field(default_factory=dict)  # profile set -> a live run learning into it


@dataclass(frozen=True, slots=True)
class MergePlan:
    copy: tuple[str, ...]  # studies to copy (renamed names), in the source's order
    skip: tuple[str, ...]  # studies already in the target with identical content
    sets: tuple[str, ...]  # profile sets to copy (renamed names)


def _hint(prefix: str) -> str:
    return "choose another --prefix" if prefix else "merge with --prefix P to copy the source's studies under other names"


def plan_merge(studies: Sequence[StudyFacts], sets: Sequence[SetFacts], target: TargetFacts, prefix: str = "") -> MergePlan:
    """Decide what to copy; MergeRefused naming the first clash (source order).

    A study is skipped when the target holds one of that name with the same digest, and copied
    when the name (and each of its runs' names) is free; anything else is a clash. A profile set
    is copied when it is new to the target. One already there with the same content is used as
    it is, but only by studies that read it: a copied study learning into it would append its
    samples to a set whose entries do not include them (`db check`: profiles = replay of
    samples). For the same reason a new set is copied with every study that learns into it.
    """
    hint = _hint(prefix)
    copy: list[str] = []
    skip: list[str] = []
    for st in studies:
        have = target.studies.get(st.name)
        if have is not None:
            if have != st.digest:
                raise MergeRefused(f"cannot merge: study {st.name!r} is already in the target with other content; {hint}")
            skip.append(st.name)
            continue
        for run in st.runs:
            if run in target.runs:
                owner = target.runs[run]
                where = f" (of study {owner!r})" if owner else ""
                raise MergeRefused(f"cannot merge: run {run!r} is already in the target{where}; {hint}")
        copy.append(st.name)
    copied = set(copy)
    new_sets: list[str] = []
    for ps in sets:
        learners = [st.name for st in studies if ps.name in st.learns]
        users = [st.name for st in studies if ps.name in st.learns or ps.name in st.reads]
        if not any(u in copied for u in users):
            continue  # only skipped studies use it: nothing of it is copied
        if ps.name in target.live:
            raise MergeRefused(
                f"cannot merge: profile set {ps.name!r} is being learnt into by run {target.live[ps.name]!r} "
                f"in the target; wait for it to finish, or {hint}"
            )
        have = target.sets.get(ps.name)
        if have is None:
            kept = [n for n in learners if n not in copied]
            if kept:
                raise MergeRefused(
                    f"cannot merge: profile set {ps.name!r} is learnt into by studies {', '.join(map(repr, learners))}, "
                    f"but only some are new to the target ({kept[0]!r} is already there without the set); {hint}"
                )
            new_sets.append(ps.name)
        elif have != ps.digest:
            raise MergeRefused(f"cannot merge: profile set {ps.name!r} is already in the target with other content; {hint}")
        else:
            learning = [n for n in learners if n in copied]
            if learning:
                raise MergeRefused(
                    f"cannot merge: study {learning[0]!r} learns into profile set {ps.name!r}, which the target "
                    f"already has from other studies; {hint}"
                )
    return MergePlan(tuple(copy), tuple(skip), tuple(new_sets))
