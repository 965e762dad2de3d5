"""``delibctl profiles``: inspect, export, import and reset learnt process profiles."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from delibctl.cli.common import check_number, check_output_path, fail, print_json, user_errors
from delibctl.cli.store_access import open_store

app = typer.Typer(help="Process profiles Q(class, process, budget): the expected prediction error (m) learnt per arm.", no_args_is_help=True)

FEATURE_VALUES = {
    "distance": ("short", "medium", "far"),
    "speed": ("slow", "medium", "fast"),
    "wall": ("wall", "no-wall"),
    "object": ("object", "no-object"),
    "direction": ("towards", "away"),
}


@app.command("list")
def list_sets(ctx: typer.Context, as_json: bool = typer.Option(False, "--json")) -> None:
    """List the profile sets with their entry and sample counts."""
    with user_errors():
        rows = open_store(ctx, write=False).profile_set_names()
    if as_json:
        print_json([{"name": n, "entries": e, "samples": s} for n, e, s in rows])
        return
    from delibctl.cli.tables import show_table

    show_table("profile sets", ("name", "entries", "samples"), [(n, str(e), str(s)) for n, e, s in rows])


def _parse_feature(spec: str) -> tuple[str, str]:
    if "=" not in spec:
        fail(f"--feature: expected NAME=VALUE (e.g. speed=fast), got {spec!r}")
    key, value = spec.split("=", 1)
    if key not in FEATURE_VALUES:
        fail(f"--feature: unknown feature {key!r} (choose from {', '.join(FEATURE_VALUES)})")
    if value not in FEATURE_VALUES[key]:
        fail(f"--feature: {key} is one of {', '.join(FEATURE_VALUES[key])}, got {value!r}")
    return key, value


@app.command()
def show(
    ctx: typer.Context,
    name: str = typer.Argument(..., help="Profile set."),
    problem_class: Optional[int] = typer.Option(None, "--class", help="Only this problem class (0..71)."),
    feature: list[str] = typer.Option([], "--feature", help="Only classes with this feature value, e.g. speed=fast (repeatable)."),
    process: Optional[str] = typer.Option(None, "--process", help="Only this process."),
    budget: Optional[float] = typer.Option(None, "--budget", help="Only this budget (ms)."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Show a profile set as a table: class, process, budget, Q (expected error, m), samples."""
    from delibctl.perception import CLASS_COUNT, ProblemClass

    if problem_class is not None and not 0 <= problem_class < CLASS_COUNT:
        fail(f"--class: must be in 0..{CLASS_COUNT - 1}, got {problem_class}")
    from delibctl.registry import process_names

    if process is not None and process not in process_names():
        fail(f"--process: unknown process {process!r} (choose from {', '.join(process_names())})")
    check_number("--budget", budget, low=0)
    wanted = [_parse_feature(f) for f in feature]
    with user_errors():
        table = open_store(ctx, write=False).load_profiles(name)
    rows = []
    for (c, d, t), p in table:
        values = ProblemClass.from_index(c).values
        if problem_class is not None and c != problem_class:
            continue
        if process is not None and d != process:
            continue
        if budget is not None and abs(t - budget) > 1e-9:
            continue
        if any(values[k] != v for k, v in wanted):
            continue
        rows.append((c, ProblemClass.from_index(c).label, d, t, p.q, p.count))
    if as_json:
        print_json([{"problem_class": c, "label": lab, "process": d, "budget_ms": t, "q_error_m": q, "count": n}
                    for c, lab, d, t, q, n in rows])
        return
    from delibctl.cli.tables import show_table

    from delibctl.perception import class_label

    # The short label (far·fast·wall·—·towards) keeps the table within 80 columns; --json has both.
    show_table(f"profile set {name}: Q = expected prediction error (m), lower is better",
               ("class", "features", "process", "budget ms", "Q error (m)", "samples"),
               [(str(c), class_label(c), d, f"{t:g}", f"{q:.4f}", str(n)) for c, lab, d, t, q, n in rows],
               caption="features: distance·speed·wall·object·direction (—: no impending collision)")
    if not rows:
        typer.echo("no entries match", err=True)


def sidecar_of(csv_file: Path) -> Path:
    """Where a CSV export's metadata (the set's name) is written: ``p.csv`` -> ``p.csv.json``."""
    from delibctl.store.export import SIDECAR_SUFFIX

    return csv_file.with_name(csv_file.name + SIDECAR_SUFFIX)


@app.command()
def export(
    ctx: typer.Context,
    name: str = typer.Argument(..., help="Profile set."),
    fmt: str = typer.Option("json", "--format", help="json, or csv: plain CSV (header, then rows); with -o F the set's name goes to F.json beside it."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="File to write (default: standard output; a CSV there carries no name: import it with --name)."),
) -> None:
    """Export a profile set losslessly (no timestamps or row ids: identical studies export identically)."""
    if fmt not in ("json", "csv"):
        fail(f"--format: json or csv, got {fmt!r}")
    check_output_path(output)
    sidecar = sidecar_of(output) if fmt == "csv" and output is not None else None
    check_output_path(sidecar)
    with user_errors():
        from delibctl.store.export import csv_sidecar, profiles_to_csv, profiles_to_json

        table = open_store(ctx, write=False).load_profiles(name)
        text = profiles_to_json(name, table) if fmt == "json" else profiles_to_csv(table)
        meta = csv_sidecar(name, text) if sidecar is not None else None
    if output is None:
        typer.echo(text, nl=False)
        return
    with user_errors():  # e.g. a path under /proc: writable by the checks, not in fact
        output.write_text(text, encoding="utf-8")
        if sidecar is not None and meta is not None:
            sidecar.write_text(meta, encoding="utf-8")


def _read_text(file: Path) -> str:
    try:
        return file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{file}: cannot read ({exc.__class__.__name__})") from None


def _name_in_sidecar(file: Path, text: str) -> str | None:
    """The set name in the CSV's sidecar, None if it has none; a wrong sidecar is an error."""
    from delibctl.store.export import name_from_sidecar

    sidecar = sidecar_of(file)
    if not sidecar.is_file():
        return None
    try:
        return name_from_sidecar(_read_text(sidecar), text)
    except ValueError as exc:
        raise ValueError(f"{sidecar}: {exc}: pass --name to import {file} as it is") from None


@app.command("import")
def import_(
    ctx: typer.Context,
    file: Path = typer.Argument(..., help="A file written by `profiles export` (json or csv)."),
    name: Optional[str] = typer.Option(None, "--name", help="Set to import into (default: the name in the file)."),
    replace: bool = typer.Option(False, "--replace", help="Overwrite an existing set of that name."),
) -> None:
    """Import an exported profile set; the result is exactly the set that was exported.

    A CSV takes its set's name from its sidecar (FILE.json, written by `export --format csv
    -o FILE`) unless --name is given; without either it is refused.
    """
    if file.is_dir():
        fail(f"{file}: is a directory")
    if not file.exists():
        fail(f"{file}: no such file")
    with user_errors():
        from delibctl.store.export import profiles_from_text

        text = _read_text(file)
        file_name, table = profiles_from_text(text)
        is_csv = not text.lstrip().startswith("{")
        target = name or file_name or (_name_in_sidecar(file, text) if is_csv else None)
        if target is None:
            missing = f" and has no sidecar {sidecar_of(file)}" if is_csv else ""
            raise ValueError(f"{file}: names no profile set{missing}: pass --name")
        from delibctl.cli.experiment_cmds import _check_name

        _check_name("--name" if name else f"{file}: name", target)
        store = open_store(ctx, write=True)
        if target in {n for n, *_ in store.profile_set_names()} and not replace:
            raise ValueError(f"profile set {target!r} exists: pass --replace to overwrite it")
        store.replace_profiles(target, table)
    typer.echo(f"imported {len(table)} entries into profile set {target!r}")


@app.command()
def reset(
    ctx: typer.Context,
    name: str = typer.Argument(..., help="Profile set."),
    yes: bool = typer.Option(False, "--yes", help="Do not ask for confirmation."),
) -> None:
    """Forget a profile set's Q and counts (runs and samples stay in the store)."""
    with user_errors():
        store = open_store(ctx, write=False)  # a missing store has nothing to reset: do not create one
        store.require_profile_set(name)  # unknown set, or one being learnt into: say so before asking
        store.check_not_learnt_into(name, "reset")
        if not yes and not typer.confirm(f"reset profile set {name!r}?", default=False):
            fail("not reset", code=1)
        store.reset_profiles(name)
    typer.echo(f"profile set {name!r} reset")
