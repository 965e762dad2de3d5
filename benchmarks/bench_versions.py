"""Two versions of delibctl side by side: the same commands under each, alternating, in one run.

Each version is a git revision of this repository built into its own virtual environment
(``pip install`` of the revision's source: the wheel a user would get), or an environment given
with ``--venv-before`` / ``--venv-after``. The commands run in pairs whose order alternates
(before-after, then after-before, ...), so a host that speeds up or slows down during the run
favours neither. Every row gives both walls, their ratio, the CPU time of the command and its
children, and the host's speed at the time (bare ``space.step`` of one scene, us per step), and
checks what must not change: each store's ``db fingerprint`` must be the same under both.

Sections:

* ``replicates``: ``reproduce --replicates 5`` (the default config, ``--workers 2``);
* ``robustness``: ``robustness --variant VARIANT`` of a default ``reproduce`` (the base study is
  built by the same version first and not timed);
* ``report``: ``report`` of a study in a store given with ``--report-db`` (e.g. the 10^7-sample
  store ``benchmarks/run.py --only scale`` builds), beyond start-up: each version's imports are
  loaded first and not counted, as ``run.py`` does.

Run:  python benchmarks/bench_versions.py --before 5c1f714 --after HEAD --only report \\
          --report-db /path/scale.db --report-study bench
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SECTIONS = ("replicates", "robustness", "report")

HOST_SPEED = r"""
import time
from delibctl import seeding
from delibctl.config import DEFAULT
from delibctl.world.field import draw_scenario
from delibctl.world.simulator import World
# run.py's host_speed: bare space.step of 50 scenes x 4,000 steps, best of three, us per step.
w = DEFAULT.world
best = float("inf")
for _ in range(3):
    total = 0.0
    for k in range(50):
        seed = seeding.trial_seed(1, 0, k)
        space = World(w, draw_scenario(w, seed, seeding.rng(seed, 0)), with_robot=True).space
        space.step(w.dt)
        t = time.perf_counter()
        for _ in range(4000):
            space.step(w.dt)
        total += time.perf_counter() - t
    best = min(best, total)
print(1e6 * best / (50 * 4000))
"""

# The command's imports first (found by running it once), then the command, timed apart.
REPORT_TIMED = r"""
import json, sys, time
args = json.loads(sys.argv[1])
import delibctl.cli.app
from typer.testing import CliRunner
for name in json.loads(sys.argv[2]):
    try:
        __import__(name)
    except Exception:
        pass
import resource
def cpu():
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime
t, c = time.perf_counter(), cpu()
result = CliRunner().invoke(delibctl.cli.app.app, args)
print(json.dumps({"work": time.perf_counter() - t, "cpu": cpu() - c, "exit": result.exit_code,
                  "out": result.output[-300:]}))
"""

REPORT_MODULES = r"""
import json, sys
import delibctl.cli.app
from typer.testing import CliRunner
before = set(sys.modules)
CliRunner().invoke(delibctl.cli.app.app, json.loads(sys.argv[1]))
print(json.dumps([m for m in sys.modules if m not in before]))
"""


def extras_for(db: str | None) -> tuple[str, ...]:
    """The package extras a store needs: the wheel alone has no PostgreSQL driver."""
    return ("postgres",) if str(db).startswith("postgresql") else ()


def build_venv(rev: str, folder: Path, extras: tuple[str, ...] = ()) -> Path:
    """A virtual environment with revision ``rev`` of this repository installed (not editable),
    with ``extras`` (e.g. ``postgres``, for a ``--report-db`` on PostgreSQL)."""
    src, venv = folder / f"src-{rev}", folder / f"venv-{rev}"
    src.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    target = f"{src}[{','.join(extras)}]" if extras else str(src)
    subprocess.run([str(venv / "bin" / "pip"), "install", "-q", target], check=True)
    return venv


def host_speed(venv: Path) -> float:
    out = subprocess.run([str(venv / "bin" / "python"), "-c", HOST_SPEED], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def timed(argv: list[str], cwd: Path) -> dict[str, float]:
    """Wall and CPU (user + sys of the command and everything it waited for) of one command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({proc.returncode}): {proc.stderr[-600:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall": wall, "cpu": cpu}


def fingerprint(venv: Path, db: Path) -> str:
    out = subprocess.run([str(venv / "bin" / "delibctl"), "--db", str(db), "db", "fingerprint", "--json"],
                         capture_output=True, text=True, check=True)
    return str(json.loads(out.stdout)["sha256"])


def replicates(venv: Path, folder: Path, tag: str) -> tuple[dict[str, float], str]:
    db = folder / f"replicates-{tag}.db"
    db.unlink(missing_ok=True)
    t = timed([str(venv / "bin" / "delibctl"), "--db", str(db), "reproduce", "--replicates", "5", "--workers", "2",
               "--json"], folder)
    return t, fingerprint(venv, db)


def robustness(venv: Path, folder: Path, tag: str, variant: str) -> tuple[dict[str, float], str]:
    db = folder / f"robustness-{tag}.db"
    db.unlink(missing_ok=True)
    exe = str(venv / "bin" / "delibctl")
    subprocess.run([exe, "--db", str(db), "reproduce", "--name", "base", "--workers", "2", "--json"], cwd=folder,
                   check=True, capture_output=True)
    t = timed([exe, "--db", str(db), "robustness", "--study", "base", "--variant", variant, "--workers", "2",
               "--json"], folder)
    return t, fingerprint(venv, db)


def report(venv: Path, folder: Path, tag: str, db: str, study: str) -> tuple[dict[str, float], str]:
    py = str(venv / "bin" / "python")
    args = ["--db", db, "report", "--study", study, "-o", str(folder / f"report-{tag}")]
    mods = subprocess.run([py, "-c", REPORT_MODULES, json.dumps(args)], capture_output=True, text=True, check=True,
                          cwd=folder).stdout.strip().splitlines()[-1]
    out = subprocess.run([py, "-c", REPORT_TIMED, json.dumps(args), mods], capture_output=True, text=True,
                         check=True, cwd=folder).stdout.strip().splitlines()[-1]
    data = json.loads(out)
    if data["exit"] != 0:
        raise SystemExit(f"report failed: {data['out']}")
    return {"wall": float(data["work"]), "cpu": float(data["cpu"])}, "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--before", default="HEAD~1", help="git revision of the baseline (default HEAD~1)")
    ap.add_argument("--after", default="HEAD", help="git revision measured against it (default HEAD)")
    ap.add_argument("--venv-before", type=Path, default=None, help="use this environment for --before")
    ap.add_argument("--venv-after", type=Path, default=None, help="use this environment for --after")
    ap.add_argument("--only", default=",".join(SECTIONS), help=f"comma-separated sections ({', '.join(SECTIONS)})")
    ap.add_argument("--pairs", type=int, default=1, help="alternating pairs per section (default 1)")
    ap.add_argument("--variant", default="tolerance*2", help="robustness: the variant to run")
    ap.add_argument("--report-db", default=None, help="report: the store (path or URL) to report from")
    ap.add_argument("--report-study", default="bench", help="report: the study to report")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows to this JSON file")
    args = ap.parse_args()
    wanted = [s.strip() for s in args.only.split(",") if s.strip()]
    if set(wanted) - set(SECTIONS):
        ap.error(f"unknown sections: {', '.join(sorted(set(wanted) - set(SECTIONS)))}")
    if "report" in wanted and args.report_db is None:
        ap.error("--only report needs --report-db")
    folder = Path(tempfile.mkdtemp(prefix="delibctl-versions-"))
    extras = extras_for(args.report_db) if "report" in wanted else ()
    venvs = {"before": args.venv_before or build_venv(args.before, folder, extras),
             "after": args.venv_after or build_venv(args.after, folder, extras)}
    jobs: dict[str, Callable[[Path, str], tuple[dict[str, float], str]]] = {
        "replicates": lambda v, tag: replicates(v, folder, tag),
        "robustness": lambda v, tag: robustness(v, folder, tag, args.variant),
        "report": lambda v, tag: report(v, folder, tag, args.report_db, args.report_study),
    }
    rows: list[dict[str, Any]] = []
    for section in wanted:
        seen: dict[str, list[dict[str, float]]] = {"before": [], "after": []}
        prints: dict[str, set[str]] = {"before": set(), "after": set()}
        for k in range(args.pairs):
            for which in (("before", "after") if k % 2 == 0 else ("after", "before")):
                speed = host_speed(venvs[which])
                t, fp = jobs[section](venvs[which], f"{which}{k}")
                seen[which].append({**t, "host_us": speed})
                prints[which].add(fp)
                print(f"[{section}] {which} pair {k}: wall {t['wall']:.2f} s, cpu {t['cpu']:.1f} s, "
                      f"host {speed:.2f} us/step, fingerprint {fp[:16]}", flush=True)
        walls = {w: statistics.geometric_mean([s["wall"] for s in seen[w]]) for w in seen}
        rows.append({"section": section, "before": walls["before"], "after": walls["after"],
                     "ratio": walls["after"] / walls["before"], "runs": seen,
                     "fingerprints_equal": prints["before"] == prints["after"] and len(prints["after"]) == 1,
                     "fingerprint": sorted(prints["after"])})
    print(f"\n{'section':<12} {'before':>10} {'after':>10} {'after/before':>13}  fingerprints")
    for r in rows:
        same = "equal" if r["fingerprints_equal"] else "DIFFER"
        print(f"{r['section']:<12} {r['before']:>9.2f}s {r['after']:>9.2f}s {r['ratio']:>13.2f}  {same}")
    if args.json is not None:
        args.json.write_text(json.dumps({"before": args.before, "after": args.after, "rows": rows,
                                         "cpus": os.cpu_count()}, indent=2), encoding="utf-8")


if __name__ == "__main__":
    main()
