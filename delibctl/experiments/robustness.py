"""Robustness: which of the paper's claims hold when a choice the result may depend on changes.

A *variant* of a study changes one setting: the time model (budget vs used), the evaluation
measure, the selection tolerance (x0.5, x2) or the collision lookahead (x0.5, x2). Each variant
is run as its own study (or group of replicates) labelled ``<study>~<variant>``, recorded as a
part of the study whose row names the variant (``"variant": key``), with the same study seed, so its replicates play the same scenes as the study's; its claims are tested the
same way. The table says, per claim, the verdict under the study and under every variant
recorded in the store. Pure except :func:`table`, which reads summaries through the store.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from delibctl.config import Config
from delibctl.experiments.reuse import Reuse

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

# The selectors the claims compare (the oracle is a reference no claim reads).
CLAIM_SELECTORS = ("coordinated", "binary", "quantitative", "random", "qualitative", "perfect")


@dataclass(frozen=True, slots=True)
class Variant:
    key: str  # the name suffix: <study>~<key>
    label: str
    change: Callable[[Config], Config]
    setting: str  # the one setting it changes, section.name
    # Its change reaches only the selection rule: a run whose selector does not read the rule
    # is the base study's own, copied rather than simulated again (experiments/reuse.py).
    rule_only: bool = False


def _scaled(section: str, name: str, factor: float) -> Callable[[Config], Config]:
    def change(cfg: Config) -> Config:
        return cfg.replace(section, **{name: getattr(getattr(cfg, section), name) * factor})

    return change


def _set(section: str, name: str, value: Any) -> Callable[[Config], Config]:
    return lambda cfg: cfg.replace(section, **{name: value})


VARIANTS: tuple[Variant, ...] = (
    Variant("time_model=used", "time model: used", _set("processes", "time_model", "used"), "processes.time_model"),
    Variant("measure=cycle", "measure: cycle end", _set("evaluation", "measure", "cycle"), "evaluation.measure"),
    Variant("tolerance*0.5", "tolerance x0.5", _scaled("learning", "tolerance", 0.5), "learning.tolerance", True),
    Variant("tolerance*2", "tolerance x2", _scaled("learning", "tolerance", 2.0), "learning.tolerance", True),
    Variant("lookahead*0.5", "lookahead x0.5", _scaled("perception", "lookahead", 0.5), "perception.lookahead"),
    Variant("lookahead*2", "lookahead x2", _scaled("perception", "lookahead", 2.0), "perception.lookahead"),
)
# Whether variants reuse the base study's runs they cannot change ($DELIBCTL_REUSE=0: simulate
# every run again, as before issue 30; the guard test compares the two). Read by the CLI.
REUSE_ENV = "DELIBCTL_REUSE"


def variant_name(study: str, variant: Variant) -> str:
    return f"{study}~{variant.key}"


def variant_config(cfg: Config, variant: Variant, runs: int | None = None) -> Config:
    """The study's config with the variant's change, only the claims' selectors, ``runs`` if given."""
    changed = variant.change(cfg)
    experiment: dict[str, Any] = {"selectors": [s for s in changed.experiment.selectors if s in CLAIM_SELECTORS]}
    if runs is not None:
        experiment["runs"] = runs
    return changed.replace("experiment", **experiment)


def reuse_of(study: str, variant: Variant) -> Reuse | None:
    """What the variant of ``study`` may take from it (None: nothing, its change reaches every run)."""
    if not variant.rule_only:
        return None
    return Reuse(variant_name(study, variant), study, variant.setting, variant.rule_only)


def verdicts(claims: list[dict[str, Any]]) -> dict[str, str]:
    return {c["claim"]: c.get("verdict", "-") for c in claims}


def robustness_table(base: dict[str, Any], variants: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """{"columns": [labels], "rows": [{"claim", "verdicts": [one per column]}]}: the study first.

    ``base`` and each of ``variants`` (label -> summary) are study summaries.
    """
    columns = [_label("this study", base), *(_label(label, v) for label, v in variants.items())]
    per = [verdicts(base["claims"]), *(verdicts(v["claims"]) for v in variants.values())]
    rows = [{"claim": claim, "verdicts": [p.get(claim, "-") for p in per]} for claim in per[0]]
    return {"columns": columns, "rows": rows}


def _label(label: str, summary: dict[str, Any]) -> str:
    runs = summary["experiment2"].get("coordinated", {}).get("runs")
    return label if runs is None else f"{label} ({runs} runs)"


def table(store: ExperienceStore, study: str, summarise: Callable[[Any, str], dict[str, Any]], base: dict[str, Any]) -> dict[str, Any] | None:
    """The robustness table of ``study`` from the variants recorded in the store (None: none are):
    its parts whose row says which variant they are, in the order of VARIANTS."""
    recorded = {i.config.get("variant"): i for i in store.list_studies(parent=study) if i.kind in ("study", "group")}
    found: dict[str, dict[str, Any]] = {}
    for v in VARIANTS:
        info = recorded.get(v.key)
        if info is not None and info.status == "completed":  # an interrupted variant is left out: `delibctl robustness` finishes it
            found[v.label] = summarise(store, info.name)
    return robustness_table(base, found) if found else None


def completed(store: ExperienceStore, name: str) -> bool:
    """Whether the study or group ``name`` is recorded and finished (its row says so once every
    batch of it is)."""
    info = store.find_study(name)
    return info is not None and info.status == "completed"


def settle_base(store: ExperienceStore, study: str, base_complete: bool) -> None:
    """The variants are the study's parts, so the study's row reads 'running' (or 'interrupted')
    while one runs (store/statuses.py) and, as a row whose parts all completed, keeps that. Once
    every variant recorded is completed, the study is completed again if its own trials were
    (``base_complete``): nothing of it is still to come."""
    parts = store.list_studies(parent=study)
    if base_complete and all(p.status == "completed" for p in parts):
        store.set_study_status(study, "completed")
