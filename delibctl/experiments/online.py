"""Online policies on a study's scenes: ``delibctl policies --study S`` (issue 14).

For every replicate of the study (or the study itself), each online policy is evaluated as the
coordinator was in experiment 2: the same runs, trials and trial seeds (common random numbers,
so policy and coordinator are paired run for run), reading the same learnt profile set and
never writing it. Each is a batch ``MEMBER:exp2:<policy>``, so the study's summary, report and
comparisons include it beside the paper's selectors; the paper's claims read only the paper's.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

from delibctl.experiments.batch import Batch
from delibctl.experiments.study import exp2_name, find_group, members, no_study, stored_config

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

# The online policies registered by delibctl itself (registry.SELECTORS), in the order.
POLICIES = ("epsilon-greedy", "ucb1", "discounted-ucb", "sliding-ucb", "softmax", "thompson")


def policy_batches(store: ExperienceStore, study: str, policies: tuple[str, ...],
                   params: dict[str, tuple[tuple[str, str], ...]]) -> list[Batch]:
    """The batches to run (or finish): per member of the study, per policy, the coordinator's
    experiment-2 plans with the policy as the selector."""
    cfg = stored_config(store, study)
    if cfg is None:
        raise no_study(store, study, " (see `delibctl studies list`)")
    out = []
    for member, member_cfg in members(study, cfg, find_group(store, study)):
        info = store.find_study(exp2_name(member, "coordinated"))
        if info is None:
            raise ValueError(f"study {member!r} has no coordinated evaluation to pair with: finish it first "
                             f"(`delibctl reproduce --name {study} --resume`)")
        coordinated = Batch.from_dict(info.name, info.config)
        for policy in policies:
            plans = tuple(dataclasses.replace(p, selector=policy, params=params.get(policy, ()))
                          for p in coordinated.plans)
            out.append(Batch(exp2_name(member, policy), "evaluate", member_cfg, plans, member, False, parent=member))
    return out


def stored_params(store: ExperienceStore, batch: Batch) -> tuple[tuple[str, str], ...] | None:
    """The parameters a stored batch of that name was started with (None: not stored yet)."""
    info = store.find_study(batch.name)
    if info is None:
        return None
    return Batch.from_dict(info.name, info.config).plans[0].params
