"""The paper's study: experiment 1 then experiment 2, as named batches in the store.

A study named S keeps its profile set under the name S, its training batch as ``S:exp1`` and
one evaluation batch per selector as ``S:exp2:<selector>``. Every selector's run r plays the
same scenes (common random numbers), so differences are paired. :func:`base_summary` reads
only the store.

A *group* of K replicates (``experiment.replicates`` > 1) is K such studies ``S-r1 .. S-rK``,
replicate k seeded ``seeding.replicate_seed(seed, k)``, recorded by one row of the studies
table named S whose config is ``{"format": "delibctl-replicates/1", ...}`` listing them. Its
summary has each replicate's tables and claims, and the tables and claims of all their paired
runs pooled.
"""

from __future__ import annotations

import contextlib

import dataclasses
from dataclasses import dataclass
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, NamedTuple

from delibctl import seeding
from delibctl.version import __version__
from delibctl.config import Config
from delibctl.coordination.selectors import SelectionRule
from delibctl.deliberation import PROCESS_NAMES
from delibctl.registry import PROCESSES, selector_class
from delibctl.experiments.analysis import (
    BlockRMS,
    TrialRow,
    comparisons,
    experiment1_rms,
    reachability_ceiling,
    summarise,
    virtual_best,
)
from delibctl.experiments.batch import Batch, mark_stopped, run_batch
from delibctl.experiments.claims import claims, finite_or_none
from delibctl.experiments.reuse import Reuse
from delibctl.experiments.batch import stored_config as stored_batch_config
from delibctl.experiments.batch import trials_saved as batch_trials_saved
from delibctl.experiments.runs import TRAIN_STREAM, VALIDATION_STREAM, RunPlan, evaluate_stream

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

QUICK = {"train_trials": 12, "block_trials": 6, "validation_trials": 4, "runs": 2, "trials": 5}
# The selectors the paper compares (the oracle and perfect are this project's references).
GROUP_FORMAT = "delibctl-replicates/1"
# A reproduce study's own row (issue 27): its batches name it as their parent. ``variant``, when
# present, is the robustness variant it is of its parent (experiments/robustness.py).
STUDY_FORMAT = "delibctl-study/1"

# The paper's figures, for side-by-side comparison (section V).
PAPER = {
    "coordinated_interceptions_pct": 70.0,
    "coordinated_time_share_of_quantitative": 0.5,
    "rms_converges_to": "between 1 and 2",
    "physical_limit_share_of_failures": 0.20,  # the paper's own term and figure
}


def exp1_name(study: str) -> str:
    return f"{study}:exp1"


def validation_name(study: str) -> str:
    return f"{study}:exp1-validation"


def exp2_name(study: str, selector: str) -> str:
    return f"{study}:exp2:{selector}"


@dataclass(frozen=True, slots=True)
class FixedArm:
    """An always-(process, budget) selector of experiment 2 (issue 26): one arm the coordinator
    chooses among, evaluated alone. ``label`` names it in tables and its batch: the process's
    own name at its largest budget where the config evaluates that control anyway (the paper's
    always-binary, -qualitative, -quantitative), else ``process@<budget>ms``."""

    label: str
    process: str
    budget_ms: float


def fixed_arms(cfg: Config) -> tuple[FixedArm, ...]:
    """Every arm of the paper's processes, cheapest process first, shallowest budget first."""
    out = []
    for name in PROCESS_NAMES:
        budgets = PROCESSES.load(name).budgets_of(cfg.processes)
        for b in budgets:
            control = b == budgets[-1] and name in cfg.experiment.selectors
            out.append(FixedArm(name if control else f"{name}@{b:g}ms", name, b))
    return tuple(out)


def evaluated(cfg: Config) -> tuple[str, ...]:
    """Every experiment-2 selector a study of ``cfg`` evaluates, by its table label: the
    config's selectors, then (with ``experiment.fixed_arms``) the arms they do not cover."""
    extra = [a.label for a in fixed_arms(cfg) if a.label not in cfg.experiment.selectors] if cfg.experiment.fixed_arms else []
    return (*cfg.experiment.selectors, *extra)


def batches(study: str, cfg: Config) -> list[Batch]:
    e = cfg.experiment
    train = tuple(RunPlan(kind="train", selector=p, seed=e.seed, stream=TRAIN_STREAM, trials=e.train_trials) for p in PROCESS_NAMES)
    out = [Batch(exp1_name(study), "train", cfg, train, study, True, parent=study)]
    # Held-out trials of each process, every budget scored, never learnt from (Figure 10).
    held = tuple(RunPlan(kind="train", selector=p, seed=e.seed, stream=VALIDATION_STREAM,
                         trials=e.validation_trials) for p in PROCESS_NAMES)
    out.append(Batch(validation_name(study), "validate", cfg, held, None, False, parent=study))
    rule = SelectionRule("tolerance", cfg.learning.tolerance)
    for selector in e.selectors:
        plans = tuple(RunPlan(kind="evaluate", selector=selector, seed=e.seed, stream=evaluate_stream(r),
                              trials=e.trials, budget_ms=None, learn=False, rule=rule) for r in range(e.runs))
        out.append(Batch(exp2_name(study, selector), "evaluate", cfg, plans,
                         study if selector_class(selector).reads_profiles else None, False, parent=study))
    if e.fixed_arms:
        for arm in fixed_arms(cfg):
            if arm.label not in e.selectors:
                plans = tuple(RunPlan(kind="evaluate", selector=arm.process, seed=e.seed,
                                      stream=evaluate_stream(r), trials=e.trials, budget_ms=arm.budget_ms)
                              for r in range(e.runs))
                out.append(Batch(exp2_name(study, arm.label), "evaluate", cfg, plans, None, False, parent=study))
    return out


def quick(cfg: Config) -> Config:
    return cfg.replace("experiment", **QUICK)


class Member(NamedTuple):
    """A replicate study of a group: its name and the seed it was trained and evaluated from."""

    study: str
    seed: int


@dataclass(frozen=True, slots=True)
class Group:
    """K replicate studies of one config, each seeded from the group's seed."""

    name: str
    cfg: Config  # the group's config; a member's differs only in its seed (and replicates = 1)
    members: tuple[Member, ...]  # replicate 1 first

    @staticmethod
    def plan(name: str, cfg: Config) -> "Group":
        e = cfg.experiment
        return Group(name, cfg, tuple(Member(replicate_name(name, k), seeding.replicate_seed(e.seed, k))
                                      for k in range(1, e.replicates + 1)))

    def member_config(self, seed: int) -> Config:
        return self.cfg.replace("experiment", seed=seed, replicates=1)

    def to_dict(self) -> dict[str, Any]:
        return {"format": GROUP_FORMAT, "config": self.cfg.to_dict(),
                "members": [{"study": n, "seed": s} for n, s in self.members]}

    @staticmethod
    def from_dict(name: str, data: dict[str, Any]) -> "Group":
        if data.get("format") != GROUP_FORMAT:
            raise ValueError(f"{name}: not a group of replicate studies")
        return Group(name, stored_batch_config(data["config"]), tuple(Member(m["study"], int(m["seed"])) for m in data["members"]))


def stored_config(store: ExperienceStore, study: str) -> Config | None:
    """The config the study (or group of replicates) ``study`` was started with; None if none is stored."""
    group = find_group(store, study)
    if group is not None:
        return group.cfg
    info = store.find_study(study)
    return None if info is None or info.kind != "study" else stored_batch_config(info.config["config"])


def no_study(store: ExperienceStore, study: str, tail: str = "") -> ValueError:
    """The one-line error for a study (or group) name the store lacks, with the near miss among
    those it has: ``no study named 'paper-s2' (did you mean 'paper-s1'?)``."""
    from delibctl.parsing import did_you_mean

    names = [i.name for i in store.list_studies() if i.kind in ("study", "group")]
    return ValueError(f"no study named {study!r}{tail}{did_you_mean(study, names)}")


def replicate_name(group: str, k: int) -> str:
    return f"{group}-r{k}"


def is_recorded(store: ExperienceStore, name: str) -> bool:
    """Whether a study or group ``name`` is recorded (started, finished or not)."""
    info = store.find_study(name)
    return info is not None and info.kind in ("study", "group")


def find_group(store: ExperienceStore, name: str) -> Group | None:
    """The group of replicates stored under ``name``, if that is what ``name`` is."""
    info = store.find_study(name)
    if info is None or info.kind != "group":
        return None
    return Group.from_dict(name, info.config)


def latest(store: ExperienceStore) -> str | None:
    """The most recently started group, or study, that belongs to nothing else (a group's
    member, a variant or a sweep's point is its parent's); None if there is none."""
    rows = [i for i in store.list_studies(top=True) if i.kind in ("study", "group")]
    return rows[-1].name if rows else None


def _study_rows(store: ExperienceStore, study: str, replicate: int) -> tuple[Config, list[BlockRMS], dict[str, list[TrialRow]]]:
    """One study's config, Figure 10 blocks and experiment-2 rows (tagged with ``replicate``)."""
    info = store.get_study(exp1_name(study))
    cfg = Batch.from_dict(info.name, info.config).cfg
    rms = experiment1_rms(
        [r[1:] for r in store.train_samples(validation_name(study))], store.snapshot_map(study)
    )
    rows: dict[str, list[TrialRow]] = {}
    for selector in (*evaluated(cfg), *added_selectors(store, study, cfg)):
        if store.find_study(exp2_name(study, selector)) is not None:
            rows[selector] = [TrialRow(*r, replicate=replicate) for r in store.trial_rows(exp2_name(study, selector))]
    return cfg, rms, rows


def added_selectors(store: ExperienceStore, study: str, cfg: Config) -> list[str]:
    """Selectors evaluated on the study's scenes after it was run (``delibctl policies``): its
    evaluate parts beyond the config's that are its experiment-2 batch of their selector (a
    decomposition step is an evaluate part too, of a changed config), in the order they were added."""
    known, out = evaluated(cfg), []
    for info in store.list_studies(parent=study, kind="evaluate"):
        # The plan's own record (no Batch built: a summary asks once per member).
        selector = str(info.config.get("plans", [{}])[0].get("selector", ""))
        if selector not in known and info.name == exp2_name(study, selector):
            out.append(selector)
    return out


def _tables(rows: dict[str, list[TrialRow]], rms: list[BlockRMS], cfg: Config) -> dict[str, Any]:
    summary = summarise(rows)
    ceiling = reachability_ceiling(rows)
    arms = fixed_arms(cfg)
    vb = virtual_best(rows, [a.label for a in arms], summary)
    vb_dict: dict[str, Any] | None = None
    if vb is not None:
        vb_dict = vb.as_dict()
        vb_dict["arm_budgets"] = {a.label: [a.process, a.budget_ms] for a in arms if a.label in vb.arms}
        if "coordinated" in summary:
            vb_dict["coordinated_gap_closed"] = finite_or_none(vb.gap_closed(summary["coordinated"].interceptions.mean))
    return {
        "experiment2": {k: v.as_dict() for k, v in summary.items()},
        "ceiling": None if ceiling is None else ceiling.as_dict(),
        "virtual_best": vb_dict,
        "comparisons": comparisons(summary),
        "claims": claims(summary, ceiling, rms, vb),
    }



def base_summary(store: ExperienceStore, study: str) -> dict[str, Any]:
    """The study's (or group's) own tables and claims, from the store; experiments/summary.py
    adds what other parts say of it (its variants, its decomposition)."""
    group = find_group(store, study)
    if group is None:
        cfg, rms, rows = _study_rows(store, study, 0)
        return {"study": study, "version": __version__, "config": cfg.to_dict(),
                "experiment1": [dataclasses.asdict(b) for b in rms], **_tables(rows, rms, cfg), "paper": PAPER}
    replicates: list[dict[str, Any]] = []
    pooled_rows: dict[str, list[TrialRow]] = {}
    pooled_rms: list[BlockRMS] = []
    exp1: list[dict[str, Any]] = []
    missing = []
    for k, (member, seed) in enumerate(group.members, 1):
        if store.find_study(exp1_name(member)) is None:
            missing.append(member)  # an interrupted group: `reproduce --resume` finishes it
            continue
        _, rms, rows = _study_rows(store, member, k)
        replicates.append({"study": member, "seed": seed, **_tables(rows, rms, group.cfg)})
        for selector, r in rows.items():
            pooled_rows.setdefault(selector, []).extend(r)
        pooled_rms += rms
        exp1 += [{**dataclasses.asdict(b), "study": member} for b in rms]
    return {"study": study, "version": __version__, "config": group.cfg.to_dict(),
            "group": {"format": GROUP_FORMAT, "members": [{"study": n, "seed": s} for n, s in group.members],
                      "missing": missing},
            "replicates": replicates, "experiment1": exp1, **_tables(pooled_rows, pooled_rms, group.cfg), "paper": PAPER}


def members(study: str, cfg: Config, group: Group | None = None) -> list[tuple[str, Config]]:
    """(name, config) of the studies ``study`` is: itself, or each replicate of its group
    (``group`` as stored, else as ``cfg`` plans it)."""
    if cfg.experiment.replicates == 1:
        return [(study, cfg)]
    group = group or Group.plan(study, cfg)
    return [(member, group.member_config(member_seed)) for member, member_seed in group.members]


def trials_saved(store: ExperienceStore, study: str, cfg: Config) -> tuple[int, int]:
    """(trials the store holds, trials planned) of the study or of every replicate of its group."""
    counts = [batch_trials_saved(store, b) for member, member_cfg in members(study, cfg, find_group(store, study))
              for b in batches(member, member_cfg)]
    return sum(saved for saved, _ in counts), sum(planned for _, planned in counts)


def run_study(
    store: ExperienceStore,
    study: str,
    cfg: Config,
    executor: Any,
    group: "Group | None" = None,
    *,
    resume: bool = False,
    progress: Callable[[int, int], Any] | None = None,
    parent: str | None = None,
    record: Mapping[str, Any] | None = None,
    reuse: Reuse | None = None,
) -> int:
    """Run (or finish) the study ``study``, or every replicate of its group; the physics steps run.

    ``group``: the stored group when resuming one. The study's row (or the group's, then each
    member's) is recorded before any of its batches runs, each batch as its part. ``parent``:
    the row the study belongs to (a variant's base, a sweep, a seeds study), and ``record``
    what that parent needs said of it in the study's row (a variant's key). ``progress(total, saved)``
    makes a context manager with ``advance(intercepted)`` (the CLI's progress bar). ``reuse``: the
    study's runs another study has already run (a robustness variant's, experiments/reuse.py).
    """
    extra = dict(record or {})
    # What to run: the one study, or every replicate of a group (recorded before any of them).
    if cfg.experiment.replicates > 1 and group is None:
        group = Group.plan(study, cfg)
        for member, _ in group.members:
            if store.find_study(member) is not None:
                raise ValueError(f"study {member!r} exists: choose another --name for this group")
        store.create_study(name=study, config={**group.to_dict(), **extra}, seed=cfg.experiment.seed,
                           kind="group", parent=parent)
    plans = [(member, member_cfg, batches(member, member_cfg)) for member, member_cfg in members(study, cfg, group)]
    for member, member_cfg, _ in plans:
        if store.find_study(member) is None:
            own = {} if group is not None else extra
            store.create_study(name=member, config={"format": STUDY_FORMAT, "config": member_cfg.to_dict(), **own},
                               seed=member_cfg.experiment.seed, kind="study",
                               parent=study if group is not None else parent)
    total = sum(p.trials for _, _, plan in plans for b in plan for p in b.plans)
    saved = sum(batch_trials_saved(store, b)[0] for _, _, plan in plans for b in plan)
    steps = 0
    try:
        with (progress(total, saved) if progress is not None else contextlib.nullcontext()) as bar:
            for member, member_cfg, plan in plans:
                for batch in plan:
                    again = resume and store.find_study(batch.name) is not None
                    out = run_batch(store, batch, executor, resume=again,
                                    on_trial=(lambda r: bar.advance(r.intercepted)) if bar is not None else (lambda r: None),
                                    reuse=(lambda b, rec: reuse.sources(store, b, rec)) if reuse is not None else None,
                                    on_copied=bar.advance if bar is not None else (lambda i: None),
                                    block_trials=member_cfg.experiment.block_trials if batch.kind == "train" else None,
                                    early_checkpoints=member_cfg.experiment.early_checkpoints)
                    steps += out.physics_steps
                store.set_study_status(member, "completed")
    except BaseException as exc:  # between two batches too: the rows say so at once
        with contextlib.suppress(Exception):
            mark_stopped(store, study, "interrupted" if isinstance(exc, KeyboardInterrupt) else "failed")
        raise
    if group is not None:
        store.set_study_status(study, "completed")
    return steps
