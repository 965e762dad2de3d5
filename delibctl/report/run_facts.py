"""What `delibctl runs show` and the web view's run page say of a run, one fact a line: its
record, where it ran (the source's commit, the library versions, the host), what was written of
its batch and of the rows above it, the settings that differ from the defaults. Values in, text
out: the CLI prints it, the web view puts it in a page."""

from __future__ import annotations

import dataclasses
import json
from typing import Any, cast


def run_record(run: object) -> dict[str, Any]:
    """A run record as JSON-ready values (times as ISO text, the provenance as the record it is)."""
    data = dataclasses.asdict(run) if dataclasses.is_dataclass(run) else dict(vars(run))  # type: ignore[arg-type]
    data.pop("config_json", None)
    if "provenance_json" in data:  # where the run ran, as the record it is (None: not recorded)
        raw = data.pop("provenance_json")
        data["provenance"] = None if raw is None else json.loads(raw)
    return {k: (v.isoformat() if hasattr(v, "isoformat") else v) for k, v in data.items()}


def row_chain(studies: dict[str, Any], name: str | None) -> list[Any]:
    """The row ``name`` and the rows above it, nearest first."""
    out: list[Any] = []
    while name is not None and name in studies and len(out) < 10:
        out.append(studies[name])
        name = studies[name].parent
    return out


def run_facts(store: Any, info: Any) -> dict[str, Any]:
    """What `runs show` (and the web view's run page) says of a run: its record, where it ran,
    what was written of its batch and of the rows that batch belongs to (nearest first), its config."""
    chain = row_chain({i.name: i for i in store.list_studies()}, info.study)
    data = run_record(info)
    data["tags"] = [t for i in chain for t in i.tag_labels]
    data["notes"] = {i.name: i.note for i in chain if i.note}
    if dataclasses.is_dataclass(info):
        data["config"] = cast(Any, info).config  # info is Any; is_dataclass narrowed it to DataclassInstance
    source = getattr(info, "source_run_id", None)
    if source is not None:  # its trials are another run's rows, stored once (store/reuse.py)
        data["reads_trials_of"] = store.get_run(int(source)).name
    return data


def provenance_lines(provenance: dict[str, Any] | None) -> list[str]:
    """Where the run ran: its source (commit, dirty or not), the library versions, the host."""
    if provenance is None:
        return ["  ran on         not recorded (stored by an older delibctl)"]
    p = {k: (v if v is not None else "?") for k, v in provenance.items()}
    commit = provenance.get("commit")
    if commit is None:
        source = "not recorded (installed from a wheel or a folder, not run from a git checkout)"
    else:
        source = commit + (" (dirty)" if provenance.get("dirty") else "")
    return [f"  source         {source}",
            (f"  libraries      python {p.get('python')}, pymunk {p.get('pymunk')}, numpy {p.get('numpy')}, "
             f"sqlalchemy {p.get('sqlalchemy')}"),
            f"  host           {p.get('host')}"]


def run_lines(data: dict) -> list[str]:  # type: ignore[type-arg]
    """A run as a reader wants it: one fact a line; of its config, what differs from the defaults."""
    from delibctl.config import DEFAULT

    done, planned = data.get("trials_done", 0), data.get("trials_planned", 0)
    pct = f" ({100 * data.get('interceptions', 0) / done:.1f}% intercepted)" if done else ""
    lines = [
        f"run {data['name']} (id {data['id']})",
        f"  batch          {data.get('study') or '-'}",
        f"  kind           {data['kind']}",
        f"  selector       {data['selector']}" + (f" (process {data['process']})" if data.get("process") else ""),
        f"  status         {data['status']}",
        f"  trials         {done} of {planned}{pct}",
        *([f"  trials of      run {data['reads_trials_of']} (id {data['source_run_id']}): stored once, read here"]
          if data.get("reads_trials_of") else []),
        f"  seed           {data['seed']} (stream {data['run_index']})",
        f"  profile set    {data.get('profile_set') or '-'}" + (" (learns into it)" if data.get("learn") else ""),
        f"  started        {data.get('created_at')}",
        f"  last update    {data.get('updated_at')}",
        f"  delibctl       {data.get('package_version')}",
        *provenance_lines(data.get("provenance")),
        f"  tags           {' '.join(data.get('tags') or ()) or '-'}",
        *(f"  note           {name}: {text}" for name, text in (data.get("notes") or {}).items()),
    ]
    config = data.get("config") or {}
    settings = config.get("config", config)  # a batch's config holds the settings under "config"
    default = DEFAULT.to_dict()
    changed = [f"{sec}.{key} = {value!r}" for sec, values in sorted(settings.items()) if isinstance(values, dict)
               for key, value in sorted(values.items()) if default.get(sec, {}).get(key, value) != value]
    lines.append("  settings       " + ("the defaults" if not changed else f"{len(changed)} differ from the defaults:"))
    lines += [f"    {c}" for c in changed]
    lines.append("  (everything: delibctl runs show --json)")
    return lines
