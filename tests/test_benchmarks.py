"""The benchmark's verdict on a "within" target (benchmarks/run.py): met only on the bound.

The benchmarks are not tests (nothing fails on speed), but the words a row prints are a claim:
a ratio whose point is under the target and whose one-sided 95% bound is not must say "not
significant", never "met".
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

RUN_PY = Path(__file__).resolve().parents[1] / "benchmarks" / "run.py"


@pytest.fixture(scope="module")
def bench() -> object:
    """benchmarks/run.py as a module; the folders it puts on sys.path as it loads are taken off
    again, so no later test imports a benchmark script by accident."""
    path = list(sys.path)
    spec = importlib.util.spec_from_file_location("bench_run", RUN_PY)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_run"] = module  # (its dataclasses look their module up while it loads)
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path[:] = path
        del sys.modules["bench_run"]
    return module


def test_the_bound_is_the_one_sided_95_percent_t_bound_of_the_log_ratios(bench: object) -> None:
    from scipy import stats

    ratios = [0.80, 1.19, 1.21, 1.34, 1.00, 0.84, 1.12, 1.31, 1.03, 1.03]  # the evening's ten pairs
    gm, upper = bench.ratio_bound(ratios)  # type: ignore[attr-defined]
    logs = [math.log(r) for r in ratios]
    mean = sum(logs) / len(logs)
    sd = math.sqrt(sum((x - mean) ** 2 for x in logs) / (len(logs) - 1))
    assert gm == pytest.approx(math.exp(mean))
    assert upper == pytest.approx(math.exp(mean + stats.t.ppf(0.95, len(logs) - 1) * sd / math.sqrt(len(logs))))
    assert gm == pytest.approx(1.073, abs=5e-4) and upper == pytest.approx(1.186, abs=5e-4)
    assert math.isnan(bench.ratio_bound([0.9])[1])  # type: ignore[attr-defined]


def test_a_within_target_is_met_only_when_its_bound_is_within(bench: object) -> None:
    within = bench.within  # type: ignore[attr-defined]
    met, says = within(1.07, 1.19, 1.10)
    assert not met and "not significant" in says
    met, says = within(0.97, 1.02, 1.10)
    assert met and "significant" in says and "not" not in says
    met, says = within(1.15, 1.30, 1.10)
    assert not met and says.startswith("above")
    met, says = within(0.9, float("nan"), 1.10)
    assert not met and "no bound" in says


ROUNDING_PY = RUN_PY.parent / "aslib_rounding.py"

# In a fresh interpreter (the patch is process-wide): the nudged run's log10 and log1p.
NUDGE_PROBE = r"""
import importlib.util, json, sys
import numpy as np
spec = importlib.util.spec_from_file_location("aslib_rounding", sys.argv[1])
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
x = np.array([9.5, 1.0, 1234.5])
before = (np.log10(x), np.log1p(x))
module.nudge_logs()
after = (np.log10(x), np.log1p(x))
print(json.dumps([bool(np.array_equal(a, np.nextafter(b, np.inf))) for a, b in zip(after, before)]))
"""


def test_the_rounding_benchmark_moves_every_log_target_exactly_one_ulp_up() -> None:
    """aslib_rounding.py's claim (docs/aslib.md, seventh round) is that its second run differs
    from the first by one ulp of the learners' log targets and nothing else."""
    import json
    import subprocess

    out = subprocess.run([sys.executable, "-c", NUDGE_PROBE, str(ROUNDING_PY)], capture_output=True, text=True,
                         check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == [True, True]


def test_the_aslib_benchmark_tables_a_folder_it_has_not_seen(tmp_path: Path) -> None:
    """benchmarks/bench_aslib.py may be pointed at a folder of published scenarios this project
    has not seen: one it cannot read, or one no selector can score, is named with the reason and
    the rest is still tabled; a gap that is undefined (one algorithm: the SBS is the VBS) is "-",
    not a crash on formatting None."""
    import json
    import shutil
    import subprocess

    from support import CSP_SCENARIO
    from test_aslib import CV_HEADER, RUNS_HEADER, RUNTIME, write

    folder = tmp_path / "scenarios"
    folder.mkdir()
    shutil.copytree(CSP_SCENARIO, folder / "CSP-Minizinc-Time-2016")
    features = "@RELATION F\n@ATTRIBUTE instance_id STRING\n@ATTRIBUTE repetition NUMERIC\n"
    features += "@ATTRIBUTE x NUMERIC\n@DATA\n"

    def scenario(name: str, n: int, algorithms: str, folds: int) -> None:
        runs = "".join(f"i{i},1,{a},{1.0 + i + k},ok\n" for i in range(n) for k, a in enumerate(algorithms))
        values = features + "".join(f"i{i},1,{i}\n" for i in range(n))
        write(folder / name, RUNTIME, RUNS_HEADER + runs, values,
              CV_HEADER + "".join(f"i{i},1,{i % folds + 1}\n" for i in range(n)))

    scenario("one-algorithm", 6, "A", 3)
    scenario("folds-of-one", 3, "AB", 2)  # a training fold of one instance: --presolve cannot search it
    (folder / "broken").mkdir()
    (folder / "broken" / "description.txt").write_text("a: [b\n", encoding="utf-8")
    out = tmp_path / "out.json"
    bench_aslib = RUN_PY.with_name("bench_aslib.py")
    done = subprocess.run([sys.executable, str(bench_aslib), str(folder), "--selectors", "bins,knn", "--presolve", "0.05",
                           "--jobs", "1", "--json", str(out)], capture_output=True, text=True, check=False, timeout=600)
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr[-3000:]
    rows = {line.split(" | ")[0].lstrip("| "): line.split(" | ") for line in done.stdout.splitlines()
            if line.startswith("| ")}
    assert set(rows) == {"scenario", "CSP-Minizinc-Time-2016", "one-algorithm", "**mean**"}, rows
    assert rows["CSP-Minizinc-Time-2016"][5] == "0.640 (classif.ksvm)"  # LLAMA's best beside it
    assert rows["one-algorithm"][3].startswith("- (") and rows["one-algorithm"][4].startswith("- (")  # no gap
    assert "broken: not in the table: " in done.stdout
    assert "folds-of-one: not in the table: no selector" in done.stdout
    assert "bins: cannot cross-validate inside a training set of 1 instance" in done.stderr
    data = json.loads(out.read_text(encoding="utf-8"))
    assert [r["scenario"] for r in data["skipped"]] == ["broken", "folds-of-one"]
    assert [r["scenario"] for r in data["runs"]] == ["CSP-Minizinc-Time-2016", "one-algorithm"]
