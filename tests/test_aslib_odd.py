"""`aslib evaluate` on odd scenarios: small, generated ones with what published scenarios can
hold (one algorithm, an algorithm or an instance that always times out, missing and constant
features, repeated runs and folds, feature steps, costs and presolving feature runs, quoted
names, quality to maximise or minimise) and folds too small for some learners. Whatever the
scenario, the command ends in a score for every selector or in one line naming the problem; no
traceback, no warning printed; and no selector beats the virtual best (where no instance is
solved while its features are computed, which can cost less than any algorithm's run).

Each case is drawn from a fixed seed, so a failure names a scenario that can be written again
(``odd_scenario(folder, seed)``). The default run takes four such cases with the quick learners;
``-m slow`` draws more, with every learner and a random choice of the command's options.
"""

from __future__ import annotations

import json
import random
import re
import warnings
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

pytest.importorskip("sklearn", reason="the learn extra (pip install 'delibctl[learn]') is not installed")

from test_aslib import CV_HEADER, RUNS_HEADER  # the runs and folds files' layout

from delibctl.cli.app import app

runner = CliRunner()
ALL = ("bins", "sbs", "regression", "linear", "classification", "pairwise", "pairregr", "svm", "partition", "knn",
       "auto", "ensemble", "stack")
QUICK = ("bins", "sbs", "knn", "regression", "partition")  # no inner cross-validation: a second or so a case
CUTOFF = 100.0


def odd_scenario(root: Path, seed: int) -> tuple[Path, dict[str, Any]]:
    """A scenario folder drawn from ``seed``, and what was drawn."""
    rng = random.Random(seed)
    o: dict[str, Any] = {
        "n": rng.choice([3, 6, 11, 20, 40]), "algos": rng.choice([1, 2, 3, 5]), "feats": rng.choice([1, 2, 4]),
        "quality": rng.random() < 0.25, "maximize": rng.random() < 0.5, "reps": rng.choice([1, 1, 2]),
        "cv_reps": rng.choice([1, 1, 2]), "folds": rng.choice([2, 3, 10]), "steps": rng.random() < 0.4,
        "costs": rng.random() < 0.5, "fstatus": rng.random() < 0.4, "quoted": rng.random() < 0.3,
        "timeout_algo": rng.random() < 0.2, "timeout_inst": rng.random() < 0.3, "const": rng.random() < 0.3,
        "missing_col": rng.random() < 0.2, "missing_rows": rng.random() < 0.2, "missing_perf": rng.random() < 0.2,
        "statuses": rng.random() < 0.3,
    }
    folder = root / f"odd-{seed}"
    folder.mkdir(parents=True)
    algos = [f"'algo {j}, v1'" if o["quoted"] else f"a{j}" for j in range(o["algos"])]
    feats = [f"f{j}" for j in range(o["feats"])]
    measure = "quality" if o["quality"] else "runtime"
    desc = [f"scenario_id: ODD{seed}", f"performance_measures: [{measure}]",
            f"maximize: [{'true' if o['quality'] and o['maximize'] else 'false'}]",
            f"performance_type: [{'solution_quality' if o['quality'] else 'runtime'}]",
            f"algorithm_cutoff_time: {'?' if o['quality'] else CUTOFF}", "algorithm_cutoff_memory: ?",
            "features_cutoff_time: 50", "features_cutoff_memory: ?"]
    steps: list[str] = []
    if o["steps"]:
        half = max(1, len(feats) // 2)
        steps = ["S1"] + (["S2"] if feats[half:] else [])
        desc += ["feature_steps:", "  S1:", "    provides:", *(f"      - {f}" for f in feats[:half])]
        if feats[half:]:
            desc += ["  S2:", "    requires:", "      - S1", "    provides:", *(f"      - {f}" for f in feats[half:])]
        desc += ["default_steps:", *(f"  - {s}" for s in steps)]
    head = ["@ATTRIBUTE instance_id STRING", "@ATTRIBUTE repetition NUMERIC"]
    runs = RUNS_HEADER.replace("runtime NUMERIC", f"{measure} NUMERIC").splitlines()  # test_aslib's layout
    values = ["@RELATION F", *head, *(f"@ATTRIBUTE {f} NUMERIC" for f in feats), "@DATA"]
    costs = ["@RELATION C", *head, *(f"@ATTRIBUTE {s} NUMERIC" for s in steps), "@DATA"]
    status = ["@RELATION S", *head, *(f"@ATTRIBUTE {s} {{ok, timeout, memout, presolved, crash, other, unknown}}"
                                      for s in steps), "@DATA"]
    cv = CV_HEADER.splitlines()
    for i in range(o["n"]):
        x = [1.0 if (o["const"] and j == 0) else rng.uniform(-5, 5) for j in range(len(feats))]
        cells = ["?" if (o["missing_col"] and j == 0) or (o["missing_rows"] and i % 4 == 0) or rng.random() < 0.05
                 else f"{v:.4f}" for j, v in enumerate(x)]
        values.append(f"i{i},1," + ",".join(cells))
        costs.append(f"i{i},1," + ",".join("?" if rng.random() < 0.1 else f"{rng.uniform(0, 5):.3f}" for _ in steps))
        status.append(f"i{i},1," + ",".join(rng.choice(["ok", "ok", "ok", "presolved", "timeout", "crash"])
                                            for _ in steps))
        for k, algo in enumerate(algos):
            lead = x[0] if k % 2 else -x[0]
            for r in range(1, o["reps"] + 1):
                if o["quality"]:
                    if o["missing_perf"] and rng.random() < 0.1:
                        runs.append(f"i{i},{r},{algo},?,crash")
                    else:
                        runs.append(f"i{i},{r},{algo},{rng.uniform(-10, 10) + lead:.4f},ok")
                    continue
                t = abs(rng.gauss(20 + 15 * lead, 10))
                if t >= CUTOFF or (o["timeout_algo"] and k == 0) or (o["timeout_inst"] and i % 5 == 0):
                    why = rng.choice(["timeout", "memout", "crash", "other"]) if o["statuses"] else "timeout"
                    runs.append(f"i{i},{r},{algo},{'?' if o['missing_perf'] and rng.random() < 0.5 else CUTOFF},{why}")
                else:
                    runs.append(f"i{i},{r},{algo},{t:.3f},ok")
        for r in range(1, o["cv_reps"] + 1):  # every fold holds an instance
            cv.append(f"i{i},{r},{i + 1 if i < o['folds'] else rng.randrange(o['folds']) + 1}")
    files = {"description.txt": desc, "algorithm_runs.arff": runs, "feature_values.arff": values, "cv.arff": cv}
    if steps and o["costs"]:
        files["feature_costs.arff"] = costs
    if steps and o["fstatus"]:
        files["feature_runstatus.arff"] = status
    for name, lines in files.items():
        (folder / name).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return folder, o


def options(rng: random.Random) -> list[str]:
    """A random choice of the command's options (some refused for some scenarios: one line)."""
    extra: list[str] = []
    if rng.random() < 0.3:
        extra += ["--presolve", *(["--presolvers", "1"] if rng.random() < 0.5 else [])]
    for flag, words in (("--repetitions", ["2"]), ("--jobs", ["2"]), ("--seed", [str(rng.randrange(100))]),
                        ("--steps", [rng.choice(["S1", "S2", "S1,S2", "S3"])])):
        if rng.random() < 0.2:
            extra += [flag, *words]
    if rng.random() < 0.2:
        extra.append("--no-feature-costs")
    return extra


def check(folder: Path, o: dict[str, Any], selectors: tuple[str, ...], extra: list[str]) -> None:
    args = ["aslib", "evaluate", str(folder), "--json", *(w for s in selectors for w in ("--selector", s)), *extra]
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        done = runner.invoke(app, args)
    what = f"{folder.name} {o} {extra}"
    assert [f"{w.category.__name__}: {w.message}" for w in seen] == [], what
    assert done.exception is None or isinstance(done.exception, SystemExit), (what, done.exception)
    if done.exit_code != 0:
        lines = done.stderr.strip().splitlines()
        assert done.exit_code == 2 and len(lines) == 1 and lines[0].startswith("error: "), (what, done.stderr)
        return
    out = json.loads(done.stdout)
    # a selector's name, then its settings in brackets or what runs ahead of it ("sbs after a pre-solver ...")
    assert [re.match(r"\w+", s["selector"]).group(0) for s in out["selectors"]] == list(selectors), what  # type: ignore[union-attr]
    worse = (lambda a, b: a < b) if out["maximize"] else (lambda a, b: a > b)  # is a worse than b
    for sel in out["selectors"]:
        assert sel["score"] is not None, (what, sel)
        if "feature_runstatus.arff" not in {p.name for p in folder.iterdir()}:
            assert not worse(out["vbs"], sel["score"] + (1e-9 if not out["maximize"] else -1e-9)), (what, sel)
        if sel["gap_closed"] is None:
            assert out["sbs"] == pytest.approx(out["vbs"]), (what, sel)  # no gap to close


# Four cases that cover the drawn kinds between them: 0 (feature steps with runs that presolve
# them, quoted names, an algorithm and some instances always timed out), 3 (missing runs, 10
# folds of 6 instances), 4 (constant and missing features, 2 folds) and 8 (quality).
@pytest.mark.parametrize("seed", [0, 3, 4, 8])
def test_odd_scenarios_end_in_scores_or_one_line(tmp_path: Path, seed: int) -> None:
    folder, o = odd_scenario(tmp_path, seed)
    check(folder, o, QUICK, [])


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(100, 160))
def test_odd_scenarios_with_every_learner_and_option(tmp_path: Path, seed: int) -> None:
    folder, o = odd_scenario(tmp_path, seed)
    rng = random.Random(-seed)
    check(folder, o, ("ensemble", *rng.sample([s for s in ALL if s != "ensemble"], 2)), options(rng))
