"""Profile sets as text: JSON or CSV, lossless and deterministic (pure functions, no I/O).

The text of ``profiles export`` and ``profiles import`` (cli/profiles.py, their one user), kept
beside them: it is a file format for the command line, not part of the coordinator.

Floats are written as ``repr(float)``, the shortest text that reads back as the same double, so
export -> import -> export is byte-identical. Rows are sorted by (class, process, budget) and
nothing volatile (timestamps, row ids) is written, so two exports of one set diff cleanly.

JSON::

    {"format": "delibctl-profiles/1", "name": "default",
     "provenance": {"class_layout": [...], "knowledge_digest": "...", "alpha": 0.1},
     "columns": ["problem_class", "process", "budget_ms", "q", "count"],
     "rows": [
      [0, "binary", 10.0, 0.0123, 4],
      ...
     ]}

CSV: plain CSV that any reader takes as it is (``csv``, pandas, a spreadsheet): a header of the
five columns, then one row per entry. The set's name, which a table has no place for, goes in a
JSON *sidecar* written beside the file (``p.csv`` -> ``p.csv.json``, see :func:`csv_sidecar`),
with the CSV's digest so a sidecar left over from another export is never taken for this one's.
A CSV read without its sidecar names no set. (delibctl before issue 11 put the name in a first
``# profile_set=NAME`` line; such files are still read.)

The set's provenance (coordination.provenance: the class layout, knowledge and alpha it was
learnt under) goes in the JSON's ``provenance`` and in the CSV's sidecar; an import records it,
so the imported set is refused under another layout just as the exported one was. A file
without it (delibctl before issue 12) imports as a set whose provenance is not recorded.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from typing import Any

from delibctl.coordination.profiles import Key, ProcessProfile, ProfileTable
from delibctl.coordination.provenance import Provenance

FORMAT = "delibctl-profiles/1"
SIDECAR_FORMAT = "delibctl-profiles-csv/1"
SIDECAR_SUFFIX = ".json"  # appended to the CSV's whole file name
COLUMNS = ("problem_class", "process", "budget_ms", "q", "count")
_NAME_PREFIX = "# profile_set="  # the name line of CSVs from before issue 11 (read, never written)


def _check_name(name: str) -> str:
    if not name or any(ch in name for ch in "\r\n\x00"):
        raise ValueError(f"a profile set name must be non-empty and on one line, got {name!r}")
    return name


def _finite_q(c: int, d: str, t: float, p: ProcessProfile) -> float:
    if not math.isfinite(p.q):
        raise ValueError(f"profile ({c}, {d}, {t!r}) has no finite q ({p.q!r}): not exportable")
    return float(p.q)


def profiles_to_json(name: str, profiles: ProfileTable, provenance: Provenance | None = None) -> str:
    meta: dict[str, Any] = {"format": FORMAT, "name": _check_name(name)}
    if provenance is not None:
        meta["provenance"] = provenance.to_dict()
    head = json.dumps({**meta, "columns": list(COLUMNS)}, sort_keys=False)
    rows = [json.dumps([c, d, float(t), _finite_q(c, d, t, p), p.count]) for (c, d, t), p in profiles]
    body = ",\n".join(" " + r for r in rows)
    return head[:-1] + ',\n "rows": [\n' + body + ("\n" if rows else "") + " ]}\n"


def profiles_to_csv(profiles: ProfileTable) -> str:
    """The table as plain CSV: the header, then one row per entry (the name goes in the sidecar)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(COLUMNS)
    for (c, d, t), p in profiles:
        w.writerow([c, d, repr(float(t)), repr(_finite_q(c, d, t, p)), p.count])
    return out.getvalue()


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def csv_sidecar(name: str, csv_text: str, provenance: Provenance | None = None) -> str:
    """The JSON written beside a CSV export: what the CSV cannot hold (the set's name and
    provenance), and the CSV's digest and row count, which tie the sidecar to that very file."""
    meta: dict[str, Any] = {"format": SIDECAR_FORMAT, "name": _check_name(name), "columns": list(COLUMNS),
                            "rows": max(sum(1 for _ in csv.reader(io.StringIO(csv_text))) - 1, 0),
                            "csv_sha256": _digest(csv_text)}
    if provenance is not None:
        meta["provenance"] = provenance.to_dict()
    return json.dumps(meta, ensure_ascii=False, indent=1) + "\n"


def name_from_sidecar(sidecar_text: str, csv_text: str) -> str:
    """The set name a sidecar gives its CSV; ValueError if it is not a sidecar or not this CSV's."""
    return _sidecar(sidecar_text, csv_text)["name"]


def provenance_from_sidecar(sidecar_text: str, csv_text: str) -> Provenance:
    """The provenance a sidecar records for its CSV (nothing recorded: all fields None)."""
    return _provenance_in(_sidecar(sidecar_text, csv_text), "sidecar")


def provenance_from_text(text: str) -> Provenance:
    """The provenance an export records (a CSV records none in itself: see its sidecar)."""
    if not text.lstrip().startswith("{"):
        return Provenance()
    return _provenance_in(json.loads(text), "provenance")


def _provenance_in(meta: dict[str, Any], where: str) -> Provenance:
    try:
        return Provenance.from_dict(meta.get("provenance"))
    except (ValueError, TypeError, KeyError) as exc:
        raise ValueError(f"{where}: provenance is malformed ({exc})") from None


def _sidecar(sidecar_text: str, csv_text: str) -> dict[str, Any]:
    try:
        meta = json.loads(sidecar_text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"not valid JSON (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(meta, dict) or meta.get("format") != SIDECAR_FORMAT:
        raise ValueError(f"not a delibctl CSV sidecar (format {SIDECAR_FORMAT!r})")
    name = meta.get("name")
    if not isinstance(name, str) or not name:
        raise ValueError(f"name: expected a non-empty string, got {name!r}")
    if meta.get("csv_sha256") != _digest(csv_text):
        raise ValueError("was written for another version of the CSV (its digest differs)")
    return meta


def profiles_from_text(text: str) -> tuple[str | None, ProfileTable]:
    """(set name or None if the file names none, table) from an export in either format.

    Malformed input raises ValueError naming the line (CSV) or row (JSON) and the field.
    """
    if text.lstrip().startswith("{"):
        return _from_json(text)
    return _from_csv(text)


# --------------------------------------------------------------------------- parsing


def _number(value: Any, where: str, field: str, parse: Any, types: Any, expected: str) -> Any:
    """A CSV cell (text, read by ``parse``) or a JSON value, as one of ``types`` (never a bool)."""
    if isinstance(value, str):
        try:
            value = parse(value.strip())
        except ValueError:
            raise ValueError(f"{where}: {field}: expected {expected}, got {value!r}") from None
    if isinstance(value, bool) or not isinstance(value, types):
        raise ValueError(f"{where}: {field}: expected {expected}, got {value!r}")
    return value


def _int(value: Any, where: str, field: str) -> int:
    value = _number(value, where, field, int, int, "a whole number")
    if value < 0:
        raise ValueError(f"{where}: {field}: must be >= 0, got {value}")
    return int(value)


def _float(value: Any, where: str, field: str) -> float:
    value = float(_number(value, where, field, float, (int, float), "a number"))
    if not math.isfinite(value):
        raise ValueError(f"{where}: {field}: must be finite, got {value!r}")
    return value


def _entry(values: list[Any], where: str, out: dict[Key, ProcessProfile]) -> None:
    if len(values) != len(COLUMNS):
        raise ValueError(f"{where}: expected {len(COLUMNS)} fields ({', '.join(COLUMNS)}), got {len(values)}")
    c = _int(values[0], where, "problem_class")
    d = values[1]
    if not isinstance(d, str) or not d.strip():
        raise ValueError(f"{where}: process: expected a process name, got {d!r}")
    d = d.strip()
    t = _float(values[2], where, "budget_ms")
    if t < 0:
        raise ValueError(f"{where}: budget_ms: must be >= 0, got {t!r}")
    q = _float(values[3], where, "q")
    n = _int(values[4], where, "count")
    if (c, d, t) in out:
        raise ValueError(f"{where}: duplicate entry for ({c}, {d}, {t!r})")
    out[(c, d, t)] = ProcessProfile(q, n)


def _reject_constant(token: str) -> float:
    raise ValueError(f"{token} is not allowed in a profile file")


def _from_json(text: str) -> tuple[str | None, ProfileTable]:
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise ValueError(f"line {exc.lineno}: not valid JSON ({exc.msg})") from None
    except ValueError as exc:
        raise ValueError(f"q: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError("not a delibctl profile file (expected a JSON object)")
    if data.get("format") == SIDECAR_FORMAT:
        raise ValueError("the sidecar of a CSV export, not the profiles: import the CSV it was written beside")
    if data.get("format") != FORMAT:
        raise ValueError(f"format: expected {FORMAT!r}, got {data.get('format')!r}")
    name = data.get("name")
    if name is not None and (not isinstance(name, str) or not name):
        raise ValueError(f"name: expected a non-empty string, got {name!r}")
    columns = data.get("columns", list(COLUMNS))
    if columns != list(COLUMNS):
        raise ValueError(f"columns: expected {list(COLUMNS)}, got {columns!r}")
    rows = data.get("rows")
    if not isinstance(rows, list):
        raise ValueError("rows: expected a list of rows")
    out: dict[Key, ProcessProfile] = {}
    for i, row in enumerate(rows, 1):
        if not isinstance(row, list):
            raise ValueError(f"row {i}: expected a list of {len(COLUMNS)} values, got {row!r}")
        _entry(row, f"row {i}", out)
    return name, ProfileTable(out)


def _from_csv(text: str) -> tuple[str | None, ProfileTable]:
    lines = text.splitlines()
    name: str | None = None
    start = 0
    while start < len(lines) and (lines[start].startswith("#") or not lines[start].strip()):
        if lines[start].startswith(_NAME_PREFIX):
            name = lines[start][len(_NAME_PREFIX) :] or None  # exactly as written: names may have spaces
        start += 1
    if start == len(lines):
        raise ValueError("no header line (expected: " + ",".join(COLUMNS) + ")")
    reader = csv.reader(lines[start:])
    header = [h.strip() for h in next(reader)]
    if header != list(COLUMNS):
        raise ValueError(f"line {start + 1}: header must be {','.join(COLUMNS)}, got {','.join(header)}")
    out: dict[Key, ProcessProfile] = {}
    for row in reader:
        if not row or all(not v.strip() for v in row):
            continue
        _entry(row, f"line {start + reader.line_num}", out)
    return name, ProfileTable(out)
