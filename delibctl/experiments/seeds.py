"""A seeds study: a stored study's config re-run as a study of its own at each of a list of
seeds, to see whether its results hold beyond the seeds it was run at.

Unlike a group of replicates (whose seeds derive from one study seed), the seeds are chosen
by the user, e.g. held-out seeds nobody tuned on. Each seed's study is recorded with the
seeds study as its parent and plays exactly the scenes ``reproduce --seed S`` of the same
config plays. The summary tests the coordinator against random and against each seed's single
best fixed arm across seeds (each seed one paired value: its mean over runs), one-sided.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from delibctl.version import __version__
from delibctl.config import Config
from delibctl.experiments.analysis import beats_verdict, mean_interval, one_sided_paired_test
from delibctl.experiments.batch import stored_config

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

SEEDS_FORMAT = "delibctl-seeds/1"


@dataclass(frozen=True, slots=True)
class Seeds:
    name: str
    study: str  # the study or group whose config is re-run
    cfg: Config  # that config, one replicate
    seeds: tuple[int, ...]

    def member(self, seed: int) -> str:
        return f"{self.name}-s{seed}"

    def member_config(self, seed: int) -> Config:
        return self.cfg.replace("experiment", seed=seed, replicates=1)

    def to_dict(self) -> dict[str, Any]:
        return {"format": SEEDS_FORMAT, "study": self.study, "seeds": list(self.seeds), "config": self.cfg.to_dict()}

    @staticmethod
    def from_dict(name: str, data: dict[str, Any]) -> "Seeds":
        if data.get("format") != SEEDS_FORMAT:
            raise ValueError(f"{name}: not a seeds study")
        return Seeds(name, str(data["study"]), stored_config(data["config"]), tuple(int(s) for s in data["seeds"]))


def parse_seeds(text: str) -> tuple[int, ...]:
    """``7,8,9`` or ``7-9`` (or both, ``1,5-7``): distinct seeds >= 0, in the order given."""
    out: list[int] = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        low, sep, high = part.partition("-")
        try:
            values = range(int(low), int(high) + 1) if sep else [int(low)]
        except ValueError:
            raise ValueError(f"--seeds: {part!r} is not a seed or a range A-B of seeds") from None
        out.extend(values)
    if not out:
        raise ValueError("--seeds: give at least one seed, e.g. --seeds 7,8,9 or --seeds 7-11")
    if any(s < 0 for s in out):
        raise ValueError(f"--seeds: seeds are >= 0, got {min(out)}")
    repeated = sorted({s for s in out if out.count(s) > 1})
    if repeated:
        raise ValueError(f"--seeds: seed {repeated[0]} given more than once")
    return tuple(out)


def plan(name: str, study: str, cfg: Config, seeds: Sequence[int]) -> Seeds:
    return Seeds(name, study, cfg.replace("experiment", replicates=1), tuple(seeds))


def find_seeds(store: ExperienceStore, name: str) -> Seeds | None:
    info = store.find_study(name)
    return None if info is None or info.kind != "seeds" else Seeds.from_dict(name, info.config)


def trials_saved(store: ExperienceStore, plan: Seeds) -> tuple[int, int]:
    from delibctl.experiments.study import trials_saved as study_trials_saved

    counts = [study_trials_saved(store, plan.member(s), plan.member_config(s)) for s in plan.seeds]
    return sum(c[0] for c in counts), sum(c[1] for c in counts)


def run_seeds(store: ExperienceStore, plan: Seeds, executor: Any, bar: Any | None = None) -> int:
    """Record the seeds study (if new), then run or finish each seed's study; the physics steps.
    ``bar``: a progress bar (``advance(intercepted)``) for every trial still to run."""
    from delibctl.experiments.study import is_recorded, run_study

    if store.find_study(plan.name) is None:
        store.create_study(name=plan.name, config=plan.to_dict(), seed=plan.seeds[0], kind="seeds")
    steps = 0
    for seed in plan.seeds:
        member = plan.member(seed)
        steps += run_study(store, member, plan.member_config(seed), executor, resume=is_recorded(store, member),
                           progress=(lambda _total, _saved: contextlib.nullcontext(bar)) if bar is not None else None,
                           parent=plan.name)
    store.set_study_status(plan.name, "completed")
    return steps


def _mean(summary: dict[str, Any], selector: str) -> float | None:
    e2 = summary["experiment2"].get(selector)
    return None if e2 is None else float(e2["interceptions_pct"]["mean"])


def across_seeds(label: str, a: list[float], b: list[float]) -> dict[str, Any]:
    """``a`` beats ``b`` across seeds: one paired value per seed, one-sided."""
    diffs = [x - y for x, y in zip(a, b, strict=True)]
    p = one_sided_paired_test(a, b, "greater")
    d = sum(diffs) / len(diffs) if diffs else float("nan")
    return {"claim": label, "seeds": len(diffs), "difference_pct": mean_interval(diffs, bounds=(-100.0, 100.0)).as_dict()
            if diffs else None, "p": p, "verdict": beats_verdict(p, d, len(diffs))}


def seeds_summary(store: ExperienceStore, plan: Seeds) -> dict[str, Any]:
    """Per seed: the coordinator's, random's and the single best fixed arm's interceptions and
    the claims' verdicts; across the seeds recorded: coordinated against random and against
    each seed's SBS, one-sided paired t over seeds."""
    from delibctl.experiments.study import is_recorded
    from delibctl.experiments.summary import study_summary

    rows: list[dict[str, Any]] = []
    for seed in plan.seeds:
        member = plan.member(seed)
        row: dict[str, Any] = {"seed": seed, "study": member, "recorded": is_recorded(store, member)}
        info = store.find_study(member)
        if info is not None and info.status == "completed":
            s = study_summary(store, member, robustness=False, decomposition=False)
            vb = s.get("virtual_best") or {}
            row.update(coordinated_pct=_mean(s, "coordinated"), random_pct=_mean(s, "random"),
                       sbs=vb.get("sbs"), sbs_pct=(vb.get("sbs_pct") or {}).get("mean"),
                       claims={c["claim"]: c["verdict"] for c in s["claims"]})
        rows.append(row)
    done = [r for r in rows if r.get("coordinated_pct") is not None]
    across = []
    with_random = [r for r in done if r.get("random_pct") is not None]
    if with_random:
        across.append(across_seeds("coordinated beats random across seeds", [r["coordinated_pct"] for r in with_random],
                              [r["random_pct"] for r in with_random]))
    with_sbs = [r for r in done if r.get("sbs_pct") is not None]
    if with_sbs:
        across.append(across_seeds("coordinated beats each seed's single best fixed arm across seeds",
                              [r["coordinated_pct"] for r in with_sbs], [r["sbs_pct"] for r in with_sbs]))
    return {"kind": "seeds", "study": plan.name, "of": plan.study, "version": __version__,
            "config": plan.cfg.to_dict(), "seeds": rows, "across": across}
