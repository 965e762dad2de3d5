"""An ``evaluate --score-all-arms`` batch as an ASlib scenario (the files' text; no I/O).

Instance = one cycle of one trial (``run3-t12-c4``: run index in the batch, trial index,
cycle); algorithm = one arm (``quantitative@100ms``); performance measures = the issue-7
prediction error (m) and the modelled reasoning time (ms), both minimised, both
solution_quality (neither is a runtime with a cutoff: a budget is spent in full, not timed out).
Features (``FEATURE_KINDS``): the problem class's bins (``distance``, ...), the percept's raw
measurements behind them (``distance_raw``, ...: issue 29, stored since revision 0010; ``?``
for a cycle stored before it, the arrival feature's "never" as :data:`NEVER_S` s), or both.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from delibctl.perception.layout import ClassLayout

MEASURES = ("prediction_error", "modelled_time")
FOLDS = 10
FEATURE_STEP = "classify"
RUN_STATUSES = ["ok", "timeout", "memout", "not_applicable", "crash", "other"]
FEATURE_STATUSES = ["ok", "timeout", "memout", "presolved", "crash", "other", "unknown"]
SCORE_ALL_ARMS_HINT = "rerun it with `delibctl evaluate ... --score-all-arms`"
FEATURE_KINDS = ("bins", "raw", "both")
NEVER_S = 1.0e6  # the arrival feature's inf (never in reach): a number every ASlib reader reads
RAW_SUFFIX = "_raw"


def arm_name(process: str, budget_ms: float) -> str:
    return f"{process}@{budget_ms:g}ms"


@dataclass(frozen=True)
class Exported:
    files: dict[str, str]  # file name -> text (readme.txt aside: the command writes it, knowing the batch)
    instances: int
    algorithms: int
    folds: int


def _yaml_list(key: str, items: Sequence[str]) -> list[str]:
    # Every string is quoted: an arm or feature name never becomes a YAML number or boolean.
    return [f"{key}:", *(f"  - {_q(i)}" for i in items)] if items else [f"{key}: []"]


def _q(text: str) -> str:
    return "'" + text.replace("'", "''") + "'"


def description(name: str, algorithms: Sequence[str], features: Sequence[str]) -> str:
    lines = [
        f"scenario_id: {_q(name)}",
        *_yaml_list("performance_measures", MEASURES),
        "maximize:", "  - false", "  - false",
        "performance_type:", "  - solution_quality", "  - solution_quality",
        # No cutoff: an arm deliberates for its budget; no memory limit is modelled.
        "algorithm_cutoff_time: '?'",
        "algorithm_cutoff_memory: '?'",
        "features_cutoff_time: '?'",
        "features_cutoff_memory: '?'",
        *_yaml_list("features_deterministic", features),
        "features_stochastic: []",
        # The arms are deterministic given the observation (the scene fixes what they see).
        *_yaml_list("algorithms_deterministic", algorithms),
        "algorithms_stochastic: []",
        "number_of_feature_steps: 1",
        *_yaml_list("default_steps", [FEATURE_STEP]),
        "feature_steps:",
        f"  {FEATURE_STEP}:",
        *("    " + line for line in _yaml_list("provides", features)),
        "metainfo_algorithms:",
    ]
    for a in algorithms:
        process, budget = a.split("@", 1)
        lines += [f"  {_q(a)}:", f"    configuration: {_q(f'process={process}, budget={budget}')}",
                  "    deterministic: true"]
    return "\n".join(lines) + "\n"


def _arff(relation: str, attributes: list[tuple[str, object]], data: list[list[object]]) -> str:
    import arff

    text: str = arff.dumps({"relation": relation, "attributes": attributes, "data": data})
    return text + "\n"


def fold_of_groups(groups: Sequence[object], folds: int = FOLDS) -> dict[object, int]:
    """Folds 1..n for groups (trial scenes) in their given order, round robin: each group, and
    so every cycle of one scene, in one fold; n = min(folds, number of groups)."""
    distinct = list(dict.fromkeys(groups))
    n = min(folds, len(distinct))
    return {g: i % n + 1 for i, g in enumerate(distinct)}


def _feature_rows(samples: np.ndarray, inverse: np.ndarray, cycles: int, layout: ClassLayout,
                  kind: str) -> tuple[list[str], list[list[object]]]:
    """The feature names and one row of values per cycle: bins, raw measurements, or both."""
    if kind not in FEATURE_KINDS:
        raise ValueError(f"--features: one of {', '.join(FEATURE_KINDS)}, got {kind!r}")
    classes = np.empty(cycles, dtype=np.int64)
    classes[inverse] = samples["problem_class"]
    names: list[str] = []
    columns: list[list[object]] = [[] for _ in range(cycles)]
    if kind in ("both", "bins"):
        names += list(layout.names)
        for row, c in zip(columns, classes):
            row.extend(int(b) for b in layout.bins(int(c)))
    if kind in ("both", "raw"):
        width = len(layout.names)
        names += [f"{n}{RAW_SUFFIX}" for n in layout.names]
        raw: list[object] = [None] * cycles
        has = "features" in (samples.dtype.names or ())
        raw_field = samples["features"] if has else [None] * len(samples)
        for i, f in zip(inverse, raw_field):
            if f is not None:
                raw[i] = f
        for row, f in zip(columns, raw):
            if isinstance(f, tuple) and len(f) == width:  # None ("?"): not recorded (before revision 0010)
                row.extend(NEVER_S if v == np.inf else float(v) for v in f)
            else:
                row.extend([None] * width)
    return names, columns


def build(name: str, samples: np.ndarray, run_index: Mapping[int, int], seeds: Mapping[tuple[int, int], int],
          layout: ClassLayout, features: str = "bins") -> Exported:
    """The scenario's files from a batch's samples (``samples_for_runs``, with ``features=True``
    for the raw ones), its runs' indices in the batch (run id -> index), each trial's seed
    ((run id, trial index) -> seed: cycles of one scene share a fold), the layout its classes
    are numbered in and which features to give (:data:`FEATURE_KINDS`)."""
    if len(samples) == 0:
        raise ValueError(f"{name}: the batch has no samples")
    arms = sorted({(str(p), float(b)) for p, b in zip(samples["process"], samples["budget_ms"])},
                  key=lambda a: (a[0], a[1]))
    algorithms = [arm_name(*a) for a in arms]
    key = np.stack([samples["run_id"], samples["trial_index"], samples["cycle"]], axis=1)
    cycles, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    if (counts != len(arms)).any():
        raise ValueError(f"{name}: not every arm was scored on every cycle: {SCORE_ALL_ARMS_HINT}")
    if not np.isfinite(samples["error"]).all() or not np.isfinite(samples["modelled_ms"]).all():
        raise ValueError(f"{name}: a sample has no error or modelled time: it cannot be exported without '?'")
    ids = [f"run{run_index[int(r)]}-t{int(t)}-c{int(c)}" for r, t, c in cycles]
    names, values = _feature_rows(samples, inverse, len(cycles), layout, features)

    arm_index = {a: i for i, a in enumerate(arms)}
    arm_of = np.array([arm_index[(str(p), float(b))] for p, b in zip(samples["process"], samples["budget_ms"])])
    # Rows instance by instance, the arms in one order: the file reads as a table.
    runs = [[ids[inverse[i]], 1, algorithms[arm_of[i]], float(samples["error"][i]), float(samples["modelled_ms"][i]), "ok"]
            for i in np.lexsort((arm_of, inverse))]
    groups = [seeds[(int(r), int(t))] for r, t, _ in cycles]
    fold = fold_of_groups(groups)
    files = {
        "description.txt": description(name, algorithms, names),
        "algorithm_runs.arff": _arff(
            f"ALGORITHM_RUNS_{name}",
            [("instance_id", "STRING"), ("repetition", "NUMERIC"), ("algorithm", "STRING"),
             *((m, "NUMERIC") for m in MEASURES), ("runstatus", RUN_STATUSES)],
            runs),
        "feature_values.arff": _arff(
            f"FEATURE_VALUES_{name}",
            [("instance_id", "STRING"), ("repetition", "NUMERIC"), *((f, "NUMERIC") for f in names)],
            [[i, 1, *v] for i, v in zip(ids, values)]),
        "feature_runstatus.arff": _arff(
            f"FEATURE_RUNSTATUS_{name}",
            [("instance_id", "STRING"), ("repetition", "NUMERIC"), (FEATURE_STEP, FEATURE_STATUSES)],
            [[i, 1, "ok"] for i in ids]),
        # The preprocessor's classification is not charged to a cycle's reasoning budget (the
        # paper's modelled time counts the predictor only): cost 0 ms.
        "feature_costs.arff": _arff(
            f"FEATURE_COSTS_{name}",
            [("instance_id", "STRING"), ("repetition", "NUMERIC"), (FEATURE_STEP, "NUMERIC")],
            [[i, 1, 0.0] for i in ids]),
        "cv.arff": _arff(
            f"CV_{name}",
            [("instance_id", "STRING"), ("repetition", "NUMERIC"), ("fold", "NUMERIC")],
            [[i, 1, fold[g]] for i, g in zip(ids, groups)]),
    }
    return Exported(files, len(ids), len(algorithms), len(set(fold.values())))

