"""``delibctl profiles``: inspect, export, import and reset learnt process profiles."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Optional

import typer

from delibctl.cli.checks import DEFAULT_PROFILES, DEFAULT_PROFILES_IS, check_name, check_number, check_output_path
from delibctl.cli.errors import fail, user_errors
from delibctl.cli.output import print_json, say_none_listed
from delibctl.cli.store_access import open_store
from delibctl.parsing import unknown

if TYPE_CHECKING:
    from delibctl.coordination.provenance import Provenance
    from delibctl.perception.layout import ClassLayout

app = typer.Typer(help="Process profiles Q(class, process, budget): the expected error (m, on the evaluation measure) learnt per arm.", no_args_is_help=True)

@app.command("list")
def list_sets(ctx: typer.Context, as_json: bool = typer.Option(False, "--json")) -> None:
    """List the profile sets with their entry and sample counts."""
    with user_errors():
        rows = open_store(ctx, write=False).profile_set_names()
    if not rows and not as_json:  # --json: the empty list says it
        say_none_listed("profile sets (`delibctl train --profiles NAME` learns one)")
    if as_json:
        print_json([{"name": n, "entries": e, "samples": s} for n, e, s in rows])
        return
    if not rows:
        return
    from delibctl.cli.tables import show_table

    show_table("profile sets", ("name", "entries", "samples"), [(n, str(e), str(s)) for n, e, s in rows])


def _implied_set(names: list[str]) -> str:
    """The set `profiles show` shows when none is named: DEFAULT_PROFILES (what evaluate and
    simulate read without --profiles) if there, else the only one; said on stderr. ValueError
    (one line, naming them) when there is none or several."""
    if DEFAULT_PROFILES in names or len(names) == 1:
        chosen = DEFAULT_PROFILES if DEFAULT_PROFILES in names else names[0]
        why = DEFAULT_PROFILES_IS if chosen == DEFAULT_PROFILES else "the store's only set"
        typer.echo(f"profile set {chosen!r} ({why}); name one to choose another", err=True)
        return chosen
    if not names:
        raise ValueError("no profile sets in this store: `delibctl train --profiles NAME` learns one")
    raise ValueError(f"name a profile set: this store has {', '.join(repr(n) for n in names)} (`delibctl profiles list`)")


def _parse_feature(spec: str, layout: ClassLayout) -> tuple[str, str]:
    """NAME=VALUE of one of the set's features (its layout's names and bins)."""
    if "=" not in spec:
        fail(f"--feature: expected NAME=VALUE (e.g. speed=fast), got {spec!r}")
    key, value = spec.split("=", 1)
    if key not in layout.names:
        fail(f"--feature: unknown feature {key!r} (this set's: {', '.join(layout.names)})")
    values = layout.features[layout.names.index(key)].values
    if value not in values:
        fail(f"--feature: {key} is one of {', '.join(values)}, got {value!r}")
    return key, value


@app.command()
def show(
    ctx: typer.Context,
    name: Optional[str] = typer.Argument(None, help="Profile set (default: 'default' if the store has it, else its only set)."),
    problem_class: Optional[int] = typer.Option(None, "--class", help="Only this problem class (0..71 in the paper's layout)."),
    feature: list[str] = typer.Option([], "--feature", help="Only classes with this feature value, e.g. speed=fast (repeatable)."),
    process: Optional[str] = typer.Option(None, "--process", help="Only this process."),
    budget: Optional[float] = typer.Option(None, "--budget", help="Only this budget (ms)."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Show a profile set as a table: class, process, budget, Q (expected error, m), samples.

    Classes are named by the layout the set was learnt under (its provenance). Without NAME: the
    set `train` learns into by default, or the store's only set (`reproduce` makes one), said on
    stderr; with several and no 'default', name one (`delibctl profiles list`)."""
    from delibctl.perception.layout import recorded_layout
    from delibctl.registry import process_names

    if process is not None and process not in process_names():
        fail(f"--process: {unknown('process', process, process_names())}")
    check_number("--budget", budget, low=0)
    with user_errors():
        store = open_store(ctx, write=False)
        if name is None:
            name = _implied_set([n for n, _, _ in store.profile_set_names()])
        table = store.load_profiles(name)
        layout = recorded_layout(store.profile_provenance(name).layout)
    if problem_class is not None and not 0 <= problem_class < layout.count:
        fail(f"--class: must be in 0..{layout.count - 1}, got {problem_class}")
    wanted = [_parse_feature(f, layout) for f in feature]
    rows = []
    for (c, d, t), p in table:
        if problem_class is not None and c != problem_class:
            continue
        if process is not None and d != process:
            continue
        if budget is not None and abs(t - budget) > 1e-9:
            continue
        values = layout.values(c) if c < layout.count else {}
        if any(values.get(k) != v for k, v in wanted):
            continue
        rows.append((c, layout.label(c) if c < layout.count else "?", d, t, p.q, p.count))
    if as_json:
        print_json([{"problem_class": c, "label": lab, "process": d, "budget_ms": t, "q_error_m": q, "count": n}
                    for c, lab, d, t, q, n in rows])
        return
    from delibctl.cli.tables import show_labelled

    # A class's label beside it when the table fits, else listed under it; --json has both.
    show_labelled(f"profile set {name}: Q = expected error (m, the evaluation measure), lower is better",
                  ("class", "process", "budget ms", "Q error (m)", "samples"),
                  [(str(c), d, f"{t:g}", f"{q:.4f}", str(n)) for c, lab, d, t, q, n in rows], 0,
                  lambda c: layout.label(c) if c < layout.count else "?",
                  caption=f"class: {'/'.join(layout.names)}")
    if not rows:
        typer.echo("no entries match", err=True)


def sidecar_of(csv_file: Path) -> Path:
    """Where a CSV export's metadata (the set's name) is written: ``p.csv`` -> ``p.csv.json``."""
    from delibctl.cli.profile_files import SIDECAR_SUFFIX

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
        from delibctl.cli.profile_files import csv_sidecar, profiles_to_csv, profiles_to_json

        store = open_store(ctx, write=False)
        table = store.load_profiles(name)
        provenance = store.profile_provenance(name)
        text = profiles_to_json(name, table, provenance) if fmt == "json" else profiles_to_csv(table)
        meta = csv_sidecar(name, text, provenance) if sidecar is not None else None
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


def _sidecar_says(file: Path, text: str) -> tuple[str | None, Provenance]:
    """The set name and provenance in the CSV's sidecar (None and nothing recorded if it has
    no sidecar); a wrong sidecar is an error."""
    from delibctl.cli.profile_files import name_from_sidecar, provenance_from_sidecar
    from delibctl.coordination.provenance import Provenance

    sidecar = sidecar_of(file)
    if not sidecar.is_file():
        return None, Provenance()
    try:
        meta = _read_text(sidecar)
        return name_from_sidecar(meta, text), provenance_from_sidecar(meta, text)
    except ValueError as exc:
        raise ValueError(f"{sidecar}: {exc}: pass --name to import {file} as it is") from None


def _sidecar_provenance_if_valid(file: Path, text: str) -> Provenance:
    try:
        return _sidecar_says(file, text)[1]
    except ValueError:  # a sidecar of another CSV: --name imports the CSV as it is
        from delibctl.coordination.provenance import Provenance

        return Provenance()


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
        from delibctl.cli.profile_files import profiles_from_text, provenance_from_text

        text = _read_text(file)
        file_name, table = profiles_from_text(text)
        is_csv = not text.lstrip().startswith("{")
        if is_csv and name:  # the CSV as it is; its sidecar, if it is this CSV's, still says how it was learnt
            sidecar_name, provenance = None, _sidecar_provenance_if_valid(file, text)
        elif is_csv:
            sidecar_name, provenance = _sidecar_says(file, text)
        else:
            sidecar_name, provenance = None, provenance_from_text(text)
        target = name or file_name or sidecar_name
        if target is None:
            missing = f" and has no sidecar {sidecar_of(file)}" if is_csv else ""
            raise ValueError(f"{file}: names no profile set{missing}: pass --name")
        check_name("--name" if name else f"{file}: name", target)
        store = open_store(ctx, write=True)
        if target in {n for n, *_ in store.profile_set_names()} and not replace:
            raise ValueError(f"profile set {target!r} exists: pass --replace to overwrite it")
        store.replace_profiles(target, table, provenance)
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
