"""An ASlib scenario as numpy arrays: parsed from the files' text, read in one function.

Only what ``aslib evaluate`` needs is parsed: description.txt (with its feature steps),
algorithm_runs.arff, feature_values.arff and cv.arff, and where the scenario has them
feature_costs.arff (what computing each feature step cost per instance, charged to a selector)
and feature_runstatus.arff (which steps solved the instance while computing features).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

REQUIRED_FILES = ("description.txt", "algorithm_runs.arff", "feature_values.arff", "cv.arff")
PERFORMANCE_TYPES = ("runtime", "solution_quality")
# The run statuses ASlib allows in algorithm_runs.arff; only "ok" is a successful run.
RUN_STATUSES = ("ok", "timeout", "memout", "not_applicable", "crash", "other")
OPTIONAL_FILES = ("feature_costs.arff", "feature_runstatus.arff")


@dataclass(frozen=True)
class Scenario:
    name: str
    description: dict[str, Any]
    measures: tuple[str, ...]
    maximize: tuple[bool, ...]
    performance_types: tuple[str, ...]
    cutoff_time: float | None  # algorithm_cutoff_time; None where the scenario says '?'
    instances: tuple[str, ...]
    algorithms: tuple[str, ...]
    features: tuple[str, ...]
    # (instances, features), repetitions averaged; NaN where a value is missing
    feature_values: np.ndarray
    # One row per line of algorithm_runs.arff: instance and algorithm (indices), the value of
    # every measure (NaN for '?') and whether the run's status is "ok".
    run_instance: np.ndarray
    run_algorithm: np.ndarray
    run_values: np.ndarray  # (rows, measures)
    run_ok: np.ndarray
    # cv.arff: CV repetition -> fold of every instance (aligned with ``instances``)
    folds: dict[int, np.ndarray]
    # Feature steps in description order, what each provides and requires, and the default
    # steps (every step where the scenario names none). step_costs: (instances, steps), the
    # mean cost over repetitions, NaN where unknown; None without feature_costs.arff.
    # presolved: (instances, steps), the step solved the instance (feature_runstatus.arff).
    feature_steps: tuple[str, ...] = ()
    step_provides: dict[str, tuple[str, ...]] = field(default_factory=dict)
    step_requires: dict[str, tuple[str, ...]] = field(default_factory=dict)
    default_steps: tuple[str, ...] = ()
    step_costs: np.ndarray | None = None
    presolved: np.ndarray | None = None

    def measure_index(self, name: str | None) -> int:
        if name is None:
            return 0
        if name not in self.measures:
            raise ValueError(f"unknown performance measure {name!r} (this scenario's: {', '.join(self.measures)})")
        return self.measures.index(name)


def read_scenario(directory: Path) -> Scenario:
    """The scenario in ``directory``: the only function here that touches files."""
    if not directory.is_dir():
        raise ValueError(f"{directory}: no such directory" if not directory.exists() else f"{directory}: not a directory")
    texts: dict[str, str] = {}
    for name in REQUIRED_FILES:
        if not (directory / name).is_file():
            raise ValueError(f"{directory / name}: missing (an ASlib scenario needs {', '.join(REQUIRED_FILES)})")
    for name in REQUIRED_FILES + OPTIONAL_FILES:
        if (directory / name).is_file():
            texts[name] = _read(directory / name)
    return parse_scenario(texts, directory.name)


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read ({exc.strerror or exc.__class__.__name__})") from None


def _yaml(text: str) -> dict[str, Any]:
    import yaml

    # ASlib writes an unknown value as '?', some scenarios unquoted, which YAML reads as a
    # mapping key: quote a bare '?' value before parsing.
    text = re.sub(r"^(\s*[^#\s][^:]*:)[ \t]*\?[ \t]*$", r"\1 '?'", text, flags=re.MULTILINE)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"description.txt: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise ValueError("description.txt: not a YAML mapping")
    return data


def _listed(data: dict[str, Any], key: str) -> list[Any]:
    value = data.get(key)
    if value is None:
        raise ValueError(f"description.txt: no {key}")
    return list(value) if isinstance(value, (list, tuple)) else [value]


def _number(value: Any) -> float | None:
    if value is None or value == "?":
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"description.txt: algorithm_cutoff_time: expected a number or '?', got {value!r}") from None


def _truth(value: Any, key: str) -> bool:
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in ("true", "yes", "1"):
        return True
    if text in ("false", "no", "0"):
        return False
    raise ValueError(f"description.txt: {key}: expected true or false, got {value!r}")


def parse_description(text: str) -> tuple[dict[str, Any], tuple[str, ...], tuple[bool, ...], tuple[str, ...], float | None]:
    data = _yaml(text)
    measures = tuple(str(m) for m in _listed(data, "performance_measures"))
    maximize = tuple(_truth(v, "maximize") for v in _listed(data, "maximize"))
    types = tuple(str(t) for t in _listed(data, "performance_type"))
    if not measures:
        raise ValueError("description.txt: performance_measures is empty")
    # One maximize / performance_type for all measures is how some scenarios say "the same".
    if len(maximize) == 1:
        maximize *= len(measures)
    if len(types) == 1:
        types *= len(measures)
    if len(maximize) != len(measures) or len(types) != len(measures):
        raise ValueError("description.txt: maximize and performance_type must have one entry per performance measure")
    for t in types:
        if t not in PERFORMANCE_TYPES:
            raise ValueError(f"description.txt: unknown performance_type {t!r} (runtime or solution_quality)")
    return data, measures, maximize, types, _number(data.get("algorithm_cutoff_time"))


def parse_arff(text: str, file: str) -> tuple[list[str], list[Any], list[list[Any]]]:
    """(column names, column types, rows) of an ARFF file; '?' is None."""
    import arff

    try:
        parsed = arff.loads(text)
    except (arff.ArffException, ValueError, IndexError, TypeError) as exc:
        raise ValueError(f"{file}: malformed ARFF ({str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__})") from None
    names = [str(n) for n, _ in parsed["attributes"]]
    return names, [t for _, t in parsed["attributes"]], parsed["data"]


def _find(names: list[str], wanted: str) -> int | None:
    """A column by name, ignoring case (scenarios differ in how they capitalise)."""
    lowered = [n.lower() for n in names]
    return lowered.index(wanted.lower()) if wanted.lower() in lowered else None


def _column(names: list[str], wanted: str, file: str) -> int:
    found = _find(names, wanted)
    if found is None:
        raise ValueError(f"{file}: no column {wanted!r}")
    return found


def _float(value: Any, file: str, column: str) -> float:
    if value is None:
        return float("nan")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{file}: {column}: not a number: {value!r}") from None


_RunTable = tuple[dict[str, int], dict[str, int], np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _columns(names: list[str], wanted: tuple[str, ...], file: str, what: str, where: str = "") -> list[int]:
    """The column of each of ``wanted``; a missing one is an error naming it."""
    out = []
    for w in wanted:
        found = _find(names, w)
        if found is None:
            raise ValueError(f"{file}: no column for {what} {w!r}{where}")
        out.append(found)
    return out


def _algorithm_runs(text: str, measures: tuple[str, ...]) -> _RunTable:
    """algorithm_runs.arff: the instances and algorithms in order of first appearance (name ->
    index), and per run its instance, algorithm, ``measures`` and whether its status is ok."""
    file = "algorithm_runs.arff"
    names, _, rows = parse_arff(text, file)
    i_inst, i_alg = _column(names, "instance_id", file), _column(names, "algorithm", file)
    i_status = _column(names, "runstatus", file)
    i_measures = _columns(names, measures, file, "performance measure", " named in description.txt")
    if not rows:
        raise ValueError(f"{file}: no algorithm runs")
    instances: dict[str, int] = {}
    algorithms: dict[str, int] = {}
    run_instance = np.empty(len(rows), dtype=np.int64)
    run_algorithm = np.empty(len(rows), dtype=np.int64)
    run_values = np.empty((len(rows), len(measures)))
    run_ok = np.empty(len(rows), dtype=bool)
    for r, row in enumerate(rows):
        if row[i_inst] is None or row[i_alg] is None:
            raise ValueError(f"{file}: row {r + 1}: missing instance_id or algorithm")
        run_instance[r] = instances.setdefault(str(row[i_inst]), len(instances))
        run_algorithm[r] = algorithms.setdefault(str(row[i_alg]), len(algorithms))
        for j, i in enumerate(i_measures):
            run_values[r, j] = _float(row[i], file, measures[j])
        status = row[i_status]
        if status is not None and str(status) not in RUN_STATUSES:
            raise ValueError(f"{file}: row {r + 1}: unknown runstatus {status!r} ({', '.join(RUN_STATUSES)})")
        run_ok[r] = status == "ok"
    return instances, algorithms, run_instance, run_algorithm, run_values, run_ok


def _feature_values(text: str, instances: dict[str, int]) -> tuple[tuple[str, ...], np.ndarray]:
    """feature_values.arff: the feature names, and each instance's values (the mean over its
    repetitions; NaN where none is known)."""
    file = "feature_values.arff"
    names, _, rows = parse_arff(text, file)
    i_inst = _column(names, "instance_id", file)
    i_rep = _find(names, "repetition")
    skip = {i_inst} if i_rep is None else {i_inst, i_rep}
    feature_columns = [i for i in range(len(names)) if i not in skip]
    features = tuple(names[i] for i in feature_columns)
    sums = np.zeros((len(instances), len(features)))
    counts = np.zeros((len(instances), len(features)))
    for row in rows:
        k = instances.get(str(row[i_inst]))
        if k is None:  # features of an instance no algorithm ran on: nothing to select for
            continue
        values = np.array([_float(row[i], file, names[i]) for i in feature_columns])
        known = ~np.isnan(values)
        sums[k, known] += values[known]
        counts[k, known] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        feature_values = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    return features, feature_values


def _folds(text: str, instances: dict[str, int]) -> dict[int, np.ndarray]:
    """cv.arff: each repetition's fold of every instance, checked to cover them all in two
    folds or more."""
    file = "cv.arff"
    names, _, rows = parse_arff(text, file)
    i_inst, i_fold = _column(names, "instance_id", file), _column(names, "fold", file)
    i_rep = _find(names, "repetition")
    folds: dict[int, np.ndarray] = {}
    for r, row in enumerate(rows):
        k = instances.get(str(row[i_inst]))
        if k is None:
            raise ValueError(f"{file}: row {r + 1}: instance {row[i_inst]!r} has no algorithm runs")
        rep = 1 if i_rep is None or row[i_rep] is None else int(_float(row[i_rep], file, "repetition"))
        fold = _float(row[i_fold], file, "fold")
        if not np.isfinite(fold):
            raise ValueError(f"{file}: row {r + 1}: missing fold")
        folds.setdefault(rep, np.full(len(instances), -1, dtype=np.int64))[k] = int(fold)
    if not folds:
        raise ValueError(f"{file}: no folds")
    inverse = {v: k for k, v in instances.items()}
    for rep, assigned in folds.items():
        if (assigned < 0).any():
            first = inverse[int(np.flatnonzero(assigned < 0)[0])]
            raise ValueError(f"{file}: repetition {rep}: instance {first!r} is in no fold")
        if len(np.unique(assigned)) < 2:
            raise ValueError(f"{file}: repetition {rep}: needs at least two folds")
    return folds


def _names(value: Any, where: str) -> tuple[str, ...]:
    if value is None or value == "" or value == "?":
        return ()
    if isinstance(value, (list, tuple)):
        return tuple(str(v) for v in value)
    if isinstance(value, str):
        return (value,)
    raise ValueError(f"description.txt: {where}: expected a list of names")


def parse_steps(description: dict[str, Any], features: tuple[str, ...]) -> tuple[
        tuple[str, ...], dict[str, tuple[str, ...]], dict[str, tuple[str, ...]], tuple[str, ...]]:
    """The feature steps (in order), what each provides and requires, and the default steps."""
    raw = description.get("feature_steps") or {}
    if not isinstance(raw, dict):
        raise ValueError("description.txt: feature_steps: expected a mapping of step names")
    steps = tuple(str(s) for s in raw)
    provides: dict[str, tuple[str, ...]] = {}
    requires: dict[str, tuple[str, ...]] = {}
    for step, spec in raw.items():
        if isinstance(spec, dict):
            provides[str(step)] = _names(spec.get("provides"), f"feature_steps: {step}: provides")
            requires[str(step)] = _names(spec.get("requires"), f"feature_steps: {step}: requires")
        else:  # the older form: a step's list is what it provides
            provides[str(step)] = _names(spec, f"feature_steps: {step}")
            requires[str(step)] = ()
    for step, needed in requires.items():
        for other in needed:
            if other not in provides:
                raise ValueError(f"description.txt: feature step {step!r} requires unknown step {other!r}")
    default = _names(description.get("default_steps"), "default_steps") or steps
    for step in default:
        if step not in provides:
            raise ValueError(f"description.txt: default_steps: unknown feature step {step!r}")
    return steps, provides, requires, default


def _step_table(text: str, file: str, instances: dict[str, int], steps: tuple[str, ...],
                cell: Any) -> np.ndarray:
    """feature_costs.arff / feature_runstatus.arff as (instances, steps), repetitions merged by
    ``cell`` (a function of the values of one instance x step)."""
    names, _, rows = parse_arff(text, file)
    i_inst = _column(names, "instance_id", file)
    columns = _columns(names, steps, file, "feature step")
    seen: dict[tuple[int, int], list[Any]] = {}
    for row in rows:
        k = instances.get(str(row[i_inst]))
        if k is None:
            continue
        for j, c in enumerate(columns):
            seen.setdefault((k, j), []).append(row[c])
    return cell(seen, (len(instances), len(steps)))


def _mean_costs(seen: dict[tuple[int, int], list[Any]], shape: tuple[int, int]) -> np.ndarray:
    out = np.full(shape, np.nan)
    for (k, j), values in seen.items():
        known = [_float(v, "feature_costs.arff", "cost") for v in values if v is not None]
        if known:
            out[k, j] = float(np.mean(known))
    return out


def _presolved(seen: dict[tuple[int, int], list[Any]], shape: tuple[int, int]) -> np.ndarray:
    out = np.zeros(shape, dtype=bool)
    for (k, j), values in seen.items():
        out[k, j] = any(v == "presolved" for v in values)
    return out


def parse_scenario(texts: dict[str, str], name: str) -> Scenario:
    """A scenario from the text of its files (keyed by file name, as REQUIRED_FILES)."""
    description, measures, maximize, types, cutoff = parse_description(texts["description.txt"])
    if "runtime" in types and cutoff is None:
        raise ValueError("description.txt: a runtime scenario needs a numeric algorithm_cutoff_time (PAR10)")
    instances, algorithms, run_instance, run_algorithm, run_values, run_ok = _algorithm_runs(
        texts["algorithm_runs.arff"], measures)
    features, feature_values = _feature_values(texts["feature_values.arff"], instances)
    folds = _folds(texts["cv.arff"], instances)
    steps, provides, requires, default = parse_steps(description, features)
    step_costs = presolved = None
    if steps and "feature_costs.arff" in texts:
        step_costs = _step_table(texts["feature_costs.arff"], "feature_costs.arff", instances, steps, _mean_costs)
    if steps and "feature_runstatus.arff" in texts:
        presolved = _step_table(texts["feature_runstatus.arff"], "feature_runstatus.arff", instances, steps, _presolved)
    return Scenario(
        name=str(description.get("scenario_id") or name), description=description, measures=measures,
        maximize=maximize, performance_types=types, cutoff_time=cutoff,
        instances=tuple(instances), algorithms=tuple(algorithms), features=features, feature_values=feature_values,
        run_instance=run_instance, run_algorithm=run_algorithm, run_values=run_values, run_ok=run_ok, folds=folds,
        feature_steps=steps, step_provides=provides, step_requires=requires, default_steps=default,
        step_costs=step_costs, presolved=presolved,
    )
