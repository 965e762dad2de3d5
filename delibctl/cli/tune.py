"""``delibctl tune``: re-run the choice of the measured constants on the tuning seeds."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer

from delibctl.cli.checks import check_counts, check_workers
from delibctl.cli.config_access import load_config
from delibctl.cli.errors import user_errors
from delibctl.cli.output import Progress, print_json


def _parse_param(text: str) -> tuple[str, list[Any]]:
    """KEY=V1,V2,... with KEY a section.setting, or A+B for two settings tried together (each
    value then A_VALUE/B_VALUE); values typed like the setting's default (a list is written
    X:Y:..., such as bin edges LOW:HIGH or features distance:speed)."""
    from delibctl.config import DEFAULT, setting_hint

    key, sep, values = text.partition("=")
    if not sep or not values:
        raise ValueError(f"--param {text!r}: expected SECTION.SETTING=V1,V2,...")
    keys = key.split("+")
    defaults = []
    for k in keys:
        section, dot, name = k.partition(".")
        if not dot or not hasattr(DEFAULT, section) or name not in DEFAULT.to_dict().get(section, {}):
            raise ValueError(f"--param {text!r}: unknown setting {k}{setting_hint(section, name)}")
        defaults.append(getattr(getattr(DEFAULT, section), name))
    out: list[Any] = []
    for raw in values.split(","):
        parts = raw.strip().split("/")
        if len(parts) != len(keys):
            raise ValueError(f"--param {key}: {raw!r} needs {len(keys)} values separated by '/'")
        typed = tuple(_typed(key, part.strip(), default) for part, default in zip(parts, defaults))
        out.append(typed if len(keys) > 1 else typed[0])
    return key, out


def _typed(key: str, raw: str, default: Any) -> Any:
    try:
        if isinstance(default, bool):
            if raw not in ("true", "false"):
                raise ValueError
            return raw == "true"
        if isinstance(default, tuple):  # a list: X:Y:...
            kind = type(default[0]) if default else str
            return tuple(kind(x) for x in raw.split(":"))
        return int(raw) if isinstance(default, int) else float(raw) if isinstance(default, float) else raw
    except ValueError:
        raise ValueError(f"--param {key}: {raw!r} is not a valid value for this setting") from None


def tune(
    config: Optional[Path] = typer.Option(None, "--config", help="TOML config (default: the built-in paper defaults)."),
    param: Optional[list[str]] = typer.Option(
        None, "--param", help="SECTION.SETTING=V1,V2,... to try, edges as LOW:HIGH (repeatable; default: every measured constant)."
    ),
    train_trials: Optional[int] = typer.Option(
        None, "--train-trials", help="Training trials per process per tuning seed (default: the config's experiment.train_trials, as the study trains)."),
    runs: int = typer.Option(5, "--runs", help="Evaluation runs per tuning seed."),
    trials: int = typer.Option(100, "--trials", help="Trials per evaluation run."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Worker processes (default: the number of cores)."),
    as_json: bool = typer.Option(False, "--json", help="Print the table and the choice as JSON."),
) -> None:
    """Choose the measured constants on the config's tuning seeds and print the table.

    One setting at a time (the others at the config's values), every tuning seed trains the
    three processes and evaluates the coordinator; the value with the most interceptions wins
    (an exact tie keeps the config's value). Nothing is written to the store. The seeds claims
    are reported on are never used.
    """
    check_counts(("--train-trials", train_trials), ("--runs", runs), ("--trials", trials))
    check_workers(workers)
    with user_errors() as on_interrupt:
        from delibctl.experiments import tuning
        from delibctl.experiments.executor import make_executor

        on_interrupt.say = lambda: "interrupted: nothing was saved (tune writes nothing) and its table was not printed"

        cfg = load_config(config)
        train_trials = cfg.experiment.train_trials if train_trials is None else train_trials
        grid = dict(_parse_param(p) for p in param) if param else dict(tuning.DEFAULT_GRID)
        for key, values in grid.items():
            for v in values:
                tuning.with_setting(cfg, key, v)  # a bad value is a one-line error before any work
        seeds = cfg.tuning.seeds
        total = tuning.trials_needed(cfg, grid, seeds, train_trials=train_trials, runs=runs, trials=trials)
        with make_executor(workers) as executor, Progress(total, "tune", quiet=as_json) as progress:
            rows = tuning.tune(cfg, grid, seeds, executor, train_trials=train_trials, runs=runs, trials=trials,
                               on_trial=progress.advance)
        table = tuning.summary(rows)
        current = {k: tuning.current_value(cfg, k) for k in grid}
        chosen = tuning.choose(rows, current)
    if as_json:
        print_json({"seeds": list(seeds), "train_trials": train_trials, "runs": runs, "trials": trials,
                    "table": [{**e, "per_seed": {str(s): p for s, p in e["per_seed"].items()}} for e in table],
                    "chosen": chosen, "config": current})
        return
    _print_tuning(table, chosen, current, seeds)


def _print_tuning(table: list[dict[str, Any]], chosen: dict[str, Any], current: dict[str, Any],
                  seeds: tuple[int, ...]) -> None:
    """Each value tried on each tuning seed, the one chosen per setting, and what the config has."""
    from delibctl.cli.tables import show_table

    rows = []
    for e in table:
        mark = "<- chosen" if chosen[e["key"]] == e["value"] else ""
        if current[e["key"]] == e["value"]:
            mark = (mark + " (config)").strip()
        rows.append((e["key"], _shown(e["key"], e["value"]),
                     *(f"{e['per_seed'][s]:.1f}" for s in seeds), f"{e['interceptions_pct']:.1f}",
                     f"{e['reasoning_ms_per_100']:,.0f}", mark))
    show_table(f"tuning seeds {', '.join(map(str, seeds))}: coordinated interceptions %",
               ("setting", "value", *(f"seed {s}" for s in seeds), "mean %", "reasoning ms/100", "chosen"), rows)
    for key, value in chosen.items():
        same = "= the config's value" if current[key] == value else f"(the config has {_shown(key, current[key])})"
        typer.echo(f"chosen {key} = {_shown(key, value)} {same}")


def _shown(key: str, value: Any) -> str:
    """A value as --param takes it: a list X:Y:..., the values of a joint key A/B."""
    def one(v: Any) -> str:
        return ":".join(map(str, v)) if isinstance(v, tuple) else str(v)

    return "/".join(one(v) for v in value) if "+" in key else one(value)


def register(app: typer.Typer) -> None:
    app.command()(tune)
