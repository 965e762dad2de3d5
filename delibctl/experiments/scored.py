"""What each cycle of a run's trials scores, worked out from the processes built for the run
before its first trial, so that its batch records it (:class:`~delibctl.store.records.ScoredArms`)
and ``db check`` reads it back: a plugin's process is then checked like the paper's three, on
a machine where the plugin is not even installed.

A trial stores one sample per scored arm per cycle (trial.run_trial, trial.Cycle.run):

- a training (or validation) run scores every budget of its process each cycle, the deeper
  chain containing the shallower ones; with ``learning.from_all_arms`` every arm of every
  process the run built;
- an evaluating run scores the one arm that acts (the selector's choice, made as the cycle
  runs), or with ``score_all_arms`` every arm of every process the run built, unless its
  selector makes its own prediction instead (``Selector.scores_all_arms`` false: perfect).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from delibctl.config import Config
from delibctl.deliberation import DeliberativeProcess, build_processes
from delibctl.deliberation.knowledge import Knowledge
from delibctl.experiments.runs import RunPlan, all_arms, plan_processes

if TYPE_CHECKING:
    from delibctl.store.records import ScoredArms


def scored_arms(plan: RunPlan, cfg: Config, processes: Mapping[str, DeliberativeProcess]) -> ScoredArms:
    """The arms each cycle of the plan's trials scores, given the processes its trials run."""
    # Imported here: delibctl.store's package imports SQLAlchemy, which a caller that only
    # plans batches never needs (tests/test_store_interface.py).
    from delibctl.store.records import ScoredArms

    # As trial.run_trial decides: training learns every arm with learning.from_all_arms; a
    # selector that makes its own prediction (perfect) scores only it, whatever is asked.
    if not plan.selector_class.scores_all_arms:
        return ScoredArms(1)
    if plan.score_all_arms or (plan.score_all_budgets and cfg.learning.from_all_arms):
        arms = all_arms(dict(processes))
    elif plan.score_all_budgets:
        arms = tuple((plan.selector, b) for b in processes[plan.selector].budgets_ms)  # its selector is its process
    else:
        return ScoredArms(1)
    # One sample per distinct budget of a process: deliberate_all keys its deliberations by budget.
    arms = tuple(dict.fromkeys(arms))
    return ScoredArms(len(arms), arms)


def scored_per_plan(cfg: Config, plans: Sequence[RunPlan], knowledge: Knowledge) -> list[ScoredArms]:
    """:func:`scored_arms` of each plan, with its processes built as its trials build them
    (runs.plan_processes: the paper's three, and a plugin's own when a plan runs it)."""
    built: dict[tuple[str, ...], dict[str, DeliberativeProcess]] = {}
    out = []
    for plan in plans:
        names = plan_processes(plan)
        if names not in built:
            built[names] = build_processes(cfg, knowledge, names)
        out.append(scored_arms(plan, cfg, built[names]))
    return out
