"""Where perfect prediction's lead comes from: ``delibctl decompose --study S`` (issue 26).

Always-quantitative (the paper's control: quantitative at its largest budget, 130 ms with the
default four links, 100 ms with Figure 8's three) and perfect prediction differ in three
ways at once: perfect's plan takes effect with no delay, it knows exactly what a collision
does, and it sees the ball's path through every collision. The decomposition takes them away
one at a time, on the study's own experiment-2 scenes:

0. the study's always-quantitative batch (``MEMBER:exp2:quantitative``, not re-run);
1. + no delay: ``processes.time_model = "free"``, quantitative at its largest budget;
2. + the exact collision law: ``processes.case_adaptation = "exact"`` as well;
3. + chains of 5 collisions: ``processes.max_chain = 5`` as well, its largest budget (5 links);
4. the study's perfect batch (``MEMBER:exp2:perfect``, not re-run).

Steps 1-3 are evaluate batches ``MEMBER:decomposition:<key>`` playing the quantitative batch's
runs (the same seeds and streams: every step is paired run for run with the others), the first
``runs`` of them if asked. Each step's increment is a paired difference with the step before;
the last one, perfect minus step 3, is "the rest". Every measure is taken over the runs all five
steps played, so the increments add up to perfect minus quantitative. Pure except the functions
that take a store, which read and write only through its interface.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from delibctl.config import Config
from delibctl.experiments.analysis import PERCENT, RunKey, TrialRow, mean_interval, paired_test, summarise
from delibctl.experiments.batch import Batch
from delibctl.experiments.study import exp2_name, find_group, members, no_study, stored_config

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

Setting = tuple[str, str, Any]  # (section, key, value) of the config


@dataclass(frozen=True, slots=True)
class Step:
    """One step of the decomposition: the study's own batch of ``selector``, or (``settings``
    given) ``selector`` at ``budget_ms`` re-run under the study's config with ``settings``
    changed (every step's on top of the study's config, not of the step before)."""

    key: str
    label: str
    settings: tuple[Setting, ...]
    selector: str
    budget_ms: float | None = None  # None: the selector's largest budget under the step's config
    own: bool = False  # the study's own experiment-2 batch of ``selector``, not re-run

    def config(self, cfg: Config) -> Config:
        for section, key, value in self.settings:
            cfg = cfg.replace(section, **{key: value})
        return cfg

    def change(self, before: Step | None = None) -> str:
        """The settings (those not already ``before``'s) as a reader types them:
        ``processes.time_model = "free"``; "" for none."""
        from delibctl.config import toml_value

        done = set(before.settings) if before is not None else set()
        return ", ".join(f"{section}.{key} = {toml_value(value)}" for section, key, value in self.settings
                         if (section, key, value) not in done)


NO_DELAY: Setting = ("processes", "time_model", "free")
EXACT_LAW: Setting = ("processes", "case_adaptation", "exact")
CHAINS_5: Setting = ("processes", "max_chain", 5)

STEPS: tuple[Step, ...] = (
    Step("quantitative", "always-quantitative, its largest budget (the paper's control)", (), "quantitative", own=True),
    Step("no-delay", "+ no delay", (NO_DELAY,), "quantitative"),
    Step("exact-law", "+ the exact collision law", (NO_DELAY, EXACT_LAW), "quantitative"),
    Step("chains-5", "+ chains of 5 collisions", (NO_DELAY, EXACT_LAW, CHAINS_5), "quantitative"),
    Step("perfect", "perfect prediction", (), "perfect", own=True),
)
RERUN = tuple(s for s in STEPS if not s.own)  # the steps `decompose` runs
REST = "the rest"  # what perfect adds beyond step 3


def batch_name(study: str, step: Step) -> str:
    """Where a step's trials are: the study's own batch, or ``STUDY:decomposition:<key>``."""
    return exp2_name(study, step.selector) if step.own else f"{study}:decomposition:{step.key}"


def largest_budget(selector: str, cfg: Config) -> float:
    from delibctl.registry import PROCESSES

    return PROCESSES.load(selector).budgets_of(cfg.processes)[-1]


def step_batch(member: str, step: Step, control: Batch, runs: int | None = None) -> Batch:
    """Step ``step`` of ``member``'s decomposition: its control batch's plans (the first
    ``runs``), with the step's selector and budget, under its config (reads no profiles)."""
    cfg = step.config(control.cfg)
    budget = step.budget_ms if step.budget_ms is not None else largest_budget(step.selector, cfg)
    plans = tuple(dataclasses.replace(p, selector=step.selector, budget_ms=budget)
                  for p in control.plans[:runs])
    return Batch(batch_name(member, step), "evaluate", cfg, plans, None, False, parent=member)


# ------------------------------------------------------------------------- through the store

def _member_names(store: ExperienceStore, study: str, cfg: Config) -> list[tuple[str, int]]:
    """(member study, replicate index as the study's summary numbers it: 0 for one study)."""
    group = find_group(store, study)
    named = members(study, cfg, group)
    return [(m, 0 if group is None else k) for k, (m, _) in enumerate(named, 1)]


def _own_batch(store: ExperienceStore, study: str, member: str, cfg: Config, selector: str) -> Batch:
    """The member's finished experiment-2 batch of ``selector``; a one-line error naming the fix."""
    info = store.find_study(exp2_name(member, selector))
    if info is None and selector not in cfg.experiment.selectors:
        raise ValueError(f"study {study!r} evaluated no {selector} (its experiment.selectors leave it out): "
                         f"the decomposition needs always-quantitative and perfect; reproduce a study whose "
                         f"config lists both (the defaults do)")
    if info is None or info.status != "completed":
        raise ValueError(f"study {member!r} has no finished {selector} evaluation to decompose: finish it first "
                         f"(`delibctl reproduce --name {study} --resume`)")
    return Batch.from_dict(info.name, info.config)


def plan(store: ExperienceStore, study: str, runs: int | None = None) -> list[Batch]:
    """The batches ``decompose`` runs or finishes: steps 1-3 of every member of the study.

    A step already stored is returned as it was started, and the steps not yet started take
    its runs (an interrupted decomposition is finished as it began); ``runs`` that differs from
    a stored step's is refused, as is more runs than the study played.
    """
    cfg = stored_config(store, study)
    if cfg is None:
        raise no_study(store, study, " (see `delibctl studies list`)")
    controls: list[tuple[str, Batch]] = []
    for member, _ in _member_names(store, study, cfg):
        controls.append((member, _own_batch(store, study, member, cfg, "quantitative")))
        _own_batch(store, study, member, cfg, "perfect")
    started: dict[str, Batch] = {}
    for member, _ in controls:
        for step in RERUN:
            info = store.find_study(batch_name(member, step))
            if info is not None:
                started[info.name] = Batch.from_dict(info.name, info.config)
    for name, batch in started.items():
        if runs is not None and runs != len(batch.plans):
            raise ValueError(f"--runs: {name!r} was started with --runs {len(batch.plans)}: leave --runs out "
                             f"(or give {len(batch.plans)}) to finish it")
        runs = len(batch.plans)
    out: list[Batch] = []
    for member, control in controls:
        if runs is not None and runs > len(control.plans):
            raise ValueError(f"--runs: study {member!r} played {len(control.plans)} evaluation runs; "
                             f"at most {len(control.plans)} can be paired with them")
        out += [started.get(batch_name(member, step)) or step_batch(member, step, control, runs) for step in RERUN]
    return out


def finished(store: ExperienceStore, batch: Batch) -> bool:
    info = store.find_study(batch.name)
    return info is not None and info.status == "completed"


def table(store: ExperienceStore, study: str) -> dict[str, Any] | None:
    """The decomposition of ``study`` from the store; None unless every member's steps 1-3 are
    recorded and finished (an interrupted one shows once `delibctl decompose` finishes it)."""
    cfg = stored_config(store, study)
    if cfg is None:
        return None
    rows: dict[str, list[TrialRow]] = {s.key: [] for s in STEPS}
    for member, replicate in _member_names(store, study, cfg):
        for step in STEPS:
            info = store.find_study(batch_name(member, step))
            if info is None or info.status != "completed":
                return None
            rows[step.key] += [TrialRow(*r, replicate=replicate) for r in store.trial_rows(info.name)]
    return decompose(rows, study)


# ------------------------------------------------------------------------------------ pure

def decompose(rows: Mapping[str, Iterable[TrialRow]], study: str = "") -> dict[str, Any]:
    """The decomposition from each step's trial rows (by step key, every step present).

    ``steps``: per step its label, the settings it changes from the study's config
    (``settings``) and from the step before (``change``), its interceptions % (t interval over
    runs) and, from step 1 on, its ``increment`` over the step before: the mean paired
    difference in points with its 95% t interval and two-sided paired p (step 4's is "the
    rest"). ``total``: perfect minus quantitative, the same way. All on the runs every step
    played (``runs``), so the increments' means add up to the total's.
    """
    summary = summarise({s.key: rows[s.key] for s in STEPS})
    per_run = {s.key: summary[s.key].per_run_interceptions for s in STEPS}
    keys: list[RunKey] = sorted(k for k in set.intersection(*(set(v) for v in per_run.values()))
                                if all(math.isfinite(v[k]) for v in per_run.values()))
    values = {key: [v[k] for k in keys] for key, v in per_run.items()}
    steps: list[dict[str, Any]] = []
    for i, step in enumerate(STEPS):
        before = STEPS[i - 1] if i else None
        entry: dict[str, Any] = {
            "key": step.key, "label": step.label, "settings": step.change() or None,
            "change": step.change(before) or None, "selector": step.selector,
            "own": step.own, "interceptions_pct": mean_interval(values[step.key], bounds=PERCENT).as_dict(),
            "increment": None,
        }
        if before is not None:
            entry["increment"] = {"label": REST if i == len(STEPS) - 1 else step.label,
                                  **_difference(values[step.key], values[before.key])}
        steps.append(entry)
    first, last = STEPS[0].key, STEPS[-1].key
    return {"study": study, "runs": len(keys), "trials": sum(1 for r in rows[first] if r.run_key in set(keys)),
            "steps": steps, "total": _difference(values[last], values[first])}


def _difference(x: list[float], y: list[float]) -> dict[str, Any]:
    """x - y run for run: mean points with the 95% t interval, two-sided paired p (None when
    it is undefined: fewer than two runs)."""
    diffs = [a - b for a, b in zip(x, y)]
    p = paired_test(x, y) if diffs else math.nan
    # Clipped to what a difference of two percentages can be (a few runs' t interval is wide).
    return {"points": mean_interval(diffs, bounds=(-100.0, 100.0)).as_dict(), "p": p if math.isfinite(p) else None}
