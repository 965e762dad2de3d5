"""A sweep: the paper's study at every point of a grid of config overrides (issue 13).

``delibctl sweep S --grid learning.alpha=0.1,0.3 --grid learning.tolerance=0.05,0.1`` is the
cartesian product of the overrides, each point a study (or group of replicates) of its own,
named ``S@alpha=0.1,tolerance=0.05`` (each key's last part; the whole key where two would
read alike), recorded by one row of the studies table named S whose config is
``{"format": "delibctl-sweep/1", ...}``: the base config, the grid and the points. Every point
plays the same scenes (the same study seed), so points differ by their settings alone.
Pure planning and reading here; the CLI runs the points (``experiments.study.run_study``).
"""

from __future__ import annotations

import itertools
import tomllib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from delibctl.config import Config, ConfigError, from_mapping, setting_hint

if TYPE_CHECKING:
    from delibctl.store.interface import ExperienceStore

SWEEP_FORMAT = "delibctl-sweep/1"
MAX_POINTS = 1000  # a grid beyond this is a typo more often than a plan


class SweepError(ValueError):
    """A grid that cannot be swept (said in one line)."""


@dataclass(frozen=True, slots=True)
class Point:
    name: str  # the study's name
    overrides: tuple[tuple[str, Any], ...]  # (section.key, value), in the grid's order
    cfg: Config


@dataclass(frozen=True, slots=True)
class Sweep:
    name: str
    base: Config
    grid: tuple[tuple[str, tuple[Any, ...]], ...]  # (section.key, values)
    points: tuple[Point, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"format": SWEEP_FORMAT, "config": self.base.to_dict(),
                "grid": [[key, list(values)] for key, values in self.grid],
                "points": [{"study": p.name, "overrides": dict(p.overrides)} for p in self.points]}

    @staticmethod
    def from_dict(name: str, data: dict[str, Any]) -> "Sweep":
        if data.get("format") != SWEEP_FORMAT:
            raise SweepError(f"{name}: not a sweep")
        return plan(name, from_mapping(data["config"]), [(k, tuple(v)) for k, v in data["grid"]])


def parse_grid(spec: str) -> tuple[str, tuple[Any, ...]]:
    """``KEY=V1,V2,...`` -> (KEY, values); each value read as TOML (a number, true/false, a
    quoted string), else taken as a bare string (``evaluation.measure=cycle,horizon``)."""
    key, sep, raw = spec.partition("=")
    key = key.strip()
    if not sep or not key or not raw.strip():
        raise SweepError(f"--grid: expected KEY=V1,V2,... (e.g. learning.alpha=0.1,0.3), got {spec!r}")
    if key.count(".") != 1:
        raise SweepError(f"--grid: {key!r}: a key is SECTION.SETTING, e.g. learning.alpha")
    values = tuple(_value(v.strip()) for v in raw.split(","))
    if any(v == "" for v in values):
        raise SweepError(f"--grid: {key}: an empty value in {raw!r}")
    if len(set(map(repr, values))) != len(values):
        raise SweepError(f"--grid: {key}: a value is given twice in {raw!r}")
    return key, values


def _value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def plan(name: str, base: Config, grid: list[tuple[str, tuple[Any, ...]]]) -> Sweep:
    """Every point of the grid over ``base``, each config validated (a bad key or value is a
    SweepError naming it, before anything runs)."""
    if not grid:
        raise SweepError("--grid: give at least one KEY=V1,V2,...")
    keys = [k for k, _ in grid]
    if len(set(keys)) != len(keys):
        raise SweepError(f"--grid: {next(k for k in keys if keys.count(k) > 1)!r} is swept twice")
    if "experiment.seed" in keys or "experiment.replicates" in keys:
        raise SweepError("--grid: experiment.seed and experiment.replicates are not swept (use --seed and --replicates)")
    count = 1
    for _, values in grid:
        count *= len(values)
    if count > MAX_POINTS:
        raise SweepError(f"--grid: {count} points (at most {MAX_POINTS})")
    labels = _labels(keys)
    points = []
    for combo in itertools.product(*(values for _, values in grid)):
        overrides = tuple(zip(keys, combo))
        data = base.to_dict()
        for key, value in overrides:
            section, setting = key.split(".")
            if section not in data or setting not in data[section]:
                raise SweepError(f"--grid: {key}: no such setting{setting_hint(section, setting)} "
                                 "(see `delibctl config show`)")
            data[section][setting] = value
        try:
            cfg = from_mapping(data)
        except ConfigError as exc:
            raise SweepError(f"--grid: {exc}") from None
        label = ",".join(f"{labels[k]}={_show(v)}" for k, v in overrides)
        points.append(Point(f"{name}@{label}", overrides, cfg))
    return Sweep(name, base, tuple((k, tuple(v)) for k, v in grid), tuple(points))


def _labels(keys: list[str]) -> dict[str, str]:
    short = {k: k.split(".")[1] for k in keys}
    clash = {s for s in short.values() if list(short.values()).count(s) > 1}
    return {k: (k if short[k] in clash else short[k]) for k in keys}


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list):
        return "[" + ";".join(_show(v) for v in value) + "]"
    return str(value)


def find_sweep(store: ExperienceStore, name: str) -> Sweep | None:
    info = store.find_study(name)
    if info is None or info.kind != "sweep":
        return None
    return Sweep.from_dict(name, info.config)


def sweep_summary(store: ExperienceStore, sweep: Sweep, selector: str = "coordinated") -> dict[str, Any]:
    """Per point: its overrides and the selector's interceptions and reasoning time (mean and
    CI over its runs), with the claims' verdicts; points not run yet are listed as missing."""
    from delibctl.experiments.study import is_recorded
    from delibctl.experiments.summary import study_summary

    rows = []
    for p in sweep.points:
        ran = is_recorded(store, p.name)
        row: dict[str, Any] = {"study": p.name, "overrides": dict(p.overrides), "recorded": ran}
        if ran:
            s = study_summary(store, p.name, robustness=False)
            e2 = s["experiment2"].get(selector)
            if e2 is not None:
                row.update(runs=e2["runs"], interceptions_pct=e2["interceptions_pct"],
                           reasoning_ms_per_100=e2["reasoning_ms_per_100"])
            row["claims"] = {c["claim"]: c["verdict"] for c in s["claims"]}
        rows.append(row)
    return {"sweep": sweep.name, "study": sweep.name, "kind": "sweep", "selector": selector,
            "config": sweep.base.to_dict(), "grid": [[k, list(v)] for k, v in sweep.grid], "points": rows}
