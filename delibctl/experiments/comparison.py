"""Two sets of trial rows side by side: the difference of their interceptions and reasoning
time, tested paired over the runs that played the same scenes (the same trial seeds run for
run), unpaired (Welch) where they did not. Pure: rows in, a dict out."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from delibctl.experiments.analysis import (
    RunKey,
    TrialRow,
    mean_interval,
    paired_test,
    summarise,
)
from delibctl.experiments.significance import welch_test


def _scenes(rows: Sequence[TrialRow]) -> dict[RunKey, tuple[int, ...]]:
    """Each run's trial seeds: two runs with the same seeds played the same scenes."""
    out: dict[RunKey, list[tuple[int, int]]] = {}
    for r in rows:
        out.setdefault(r.run_key, []).append((r.trial_index, r.seed))
    return {k: tuple(seed for _, seed in sorted(v)) for k, v in out.items()}


def _welch(a: Sequence[float], b: Sequence[float]) -> float:
    if len(a) < 2 or len(b) < 2:
        return math.nan
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return 1.0 if a[0] == b[0] else 0.0
    return welch_test(a, b)


def compare_rows(a: Sequence[TrialRow], b: Sequence[TrialRow]) -> dict[str, Any]:
    """Interceptions and reasoning time of ``a`` against ``b``: two-sided tests, paired over the
    runs that played the same scenes when there are at least two, else Welch's unpaired test."""
    sa, sb = summarise({"a": a, "b": b}).values()
    scenes_a, scenes_b = _scenes(a), _scenes(b)
    shared = sorted(k for k in set(scenes_a) & set(scenes_b) if scenes_a[k] == scenes_b[k])
    out: dict[str, Any] = {"paired_runs": len(shared), "alternative": "two-sided",
                           "interceptions_diff_pct": sa.interceptions.mean - sb.interceptions.mean,
                           "time_ratio": sa.reasoning_ms.mean / sb.reasoning_ms.mean if sb.reasoning_ms.mean else math.nan}
    if len(shared) >= 2:
        out["test"] = "paired t (same scenes)"
        for key, per_a, per_b in (("interceptions_p", sa.per_run_interceptions, sb.per_run_interceptions),
                                  ("time_p", sa.per_run_ms, sb.per_run_ms)):
            out[key] = paired_test([per_a[k] for k in shared], [per_b[k] for k in shared])
        diffs = [sa.per_run_interceptions[k] - sb.per_run_interceptions[k] for k in shared]
        out["interceptions_diff_ci"] = mean_interval(diffs, bounds=(-100.0, 100.0)).as_dict()
    else:
        out["test"] = "Welch t (different scenes)"
        out["interceptions_p"] = _welch(list(sa.per_run_interceptions.values()), list(sb.per_run_interceptions.values()))
        out["time_p"] = _welch(list(sa.per_run_ms.values()), list(sb.per_run_ms.values()))
        out["interceptions_diff_ci"] = None
    return out
