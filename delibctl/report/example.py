"""The report's example trial as a figure task: what replaying one stored coordinated trial
needs, read from the store by build.py, and the replay itself, pure, done where the figure is
drawn (a figure worker), so that it runs beside the study summary rather than before it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

# Imported here, not when a trial is replayed: the report command loads this module before it
# starts its figure workers, which then have them (a forked worker would import them itself).
from delibctl.deliberation import build_processes
from delibctl.experiments.runs import make_selector
from delibctl.trial import run_trial

if TYPE_CHECKING:
    from delibctl.config import Config, WorldConfig
    from delibctl.coordination.profiles import ProfileTable
    from delibctl.deliberation.knowledge import Knowledge
    from delibctl.experiments.runs import RunPlan
    from delibctl.trial import TrialResult


@dataclass(frozen=True)
class Replay:
    """One stored trial to replay: its batch's config and run plan, the trial's index, the
    stored knowledge (None: acquire it again, older batches), the study's profiles and the title."""

    cfg: Config
    plan: RunPlan
    index: int
    knowledge: Knowledge | None
    profiles: ProfileTable
    title: str

    def replay(self) -> tuple[WorldConfig, TrialResult, str]:
        """(world config, the trial re-simulated with its trajectory, title): what the figure draws."""
        processes = build_processes(self.cfg, self.knowledge)
        selector = make_selector(self.plan, self.cfg, processes, self.profiles)
        result = run_trial(self.cfg, self.plan.seed_of(self.index), selector, processes, record_trajectory=True)
        return self.cfg.world, result, self.title
