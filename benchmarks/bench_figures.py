"""The report's figures one by one, two versions of delibctl side by side: CPU per figure.

``bench_versions.py --only report`` times the whole command, whose wall follows how much of the
cores the host leaves it. This takes the figures apart: in one process per version, each figure
of a stored study is drawn and saved ``--repeats`` times (the first drawing is not counted: fonts,
caches) and its least CPU time kept, and so is the study summary's. The versions alternate
round by round, so a host that speeds up or slows down favours neither. Each version is a git
revision installed from its source into its own environment (bench_versions.build_venv), or an
environment given with ``--venv-before`` / ``--venv-after``.

Run:  python benchmarks/bench_figures.py --db /path/scale.db --study bench --before a5199c5 --after HEAD
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

from bench_versions import build_venv, extras_for

# In the version's own environment: (name, least CPU seconds) of the summary and each figure.
PER_FIGURE = r"""
import json, sys, time
from pathlib import Path
import delibctl.report.build as B
from delibctl.experiments.study import exp2_name
from delibctl.experiments.summary import study_summary
from delibctl.store import open_store, resolve_url
db, study, repeats, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), Path(sys.argv[4])
out.mkdir(parents=True, exist_ok=True)
def least(f):
    f()
    best = float("inf")
    for _ in range(repeats):
        t = time.process_time()
        f()
        best = min(best, time.process_time() - t)
    return best
with open_store(resolve_url(db), create=False) as store:
    rows = {"summary": least(lambda: study_summary(store, study))}
    summary = study_summary(store, study)
    data = {"choices_heatmap.png": B.pooled_choices(store, [exp2_name(study, "coordinated")]),
            "example_trial.png": B._example_trial(store, study)}  # the replay included, as a worker plays it
for name in B.FIGURES:
    figure = (name, data.get(name, summary))
    rows[name] = least(lambda: B.draw_figure(out, figure))
print(json.dumps(rows))
"""


def per_figure(venv: Path, db: str, study: str, repeats: int, out: Path) -> dict[str, float]:
    # Run from the output folder: `python -c` puts the working directory first on sys.path, and
    # from a checkout that would import the checkout's delibctl instead of the version's.
    done = subprocess.run([str(venv / "bin" / "python"), "-c", PER_FIGURE, db, study, str(repeats), str(out)],
                          capture_output=True, text=True, check=True, cwd=out.parent)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--db", required=True, help="the store (path or URL), e.g. run.py's 10^7 store")
    ap.add_argument("--study", default="bench", help="the study to draw (default bench)")
    ap.add_argument("--before", default="HEAD~1", help="git revision of the baseline (default HEAD~1)")
    ap.add_argument("--after", default="HEAD", help="git revision measured against it (default HEAD)")
    ap.add_argument("--venv-before", type=Path, default=None, help="use this environment for --before")
    ap.add_argument("--venv-after", type=Path, default=None, help="use this environment for --after")
    ap.add_argument("--repeats", type=int, default=7, help="drawings per figure, the least kept (default 7)")
    ap.add_argument("--rounds", type=int, default=2, help="alternating rounds (default 2)")
    ap.add_argument("--json", type=Path, default=None, help="also write every round's figures to this file")
    args = ap.parse_args()
    if args.repeats < 1 or args.rounds < 1:
        ap.error("--repeats and --rounds must be at least 1")
    folder = Path(tempfile.mkdtemp(prefix="delibctl-figures-"))
    venvs = {"before": args.venv_before or build_venv(args.before, folder, extras_for(args.db)),
             "after": args.venv_after or build_venv(args.after, folder, extras_for(args.db))}
    seen: dict[str, list[dict[str, float]]] = {"before": [], "after": []}
    for k in range(args.rounds):
        for which in (("before", "after") if k % 2 == 0 else ("after", "before")):
            row = per_figure(venvs[which], args.db, args.study, args.repeats, folder / which)
            seen[which].append(row)
            print(f"round {k} {which}: " + ", ".join(f"{n} {s:.3f}" for n, s in row.items()), flush=True)
    names = list(seen["after"][0])
    print(f"\n{'CPU s, least of all rounds':<30} {'before':>8} {'after':>8} {'after/before':>13}")
    least = {w: {n: min(r[n] for r in seen[w]) for n in names} for w in seen}
    for w in least:  # every figure together, the summary left out
        least[w]["figures"] = sum(s for n, s in least[w].items() if n != "summary")
    for name in [*names, "figures"]:
        b, a = least["before"][name], least["after"][name]
        print(f"{name:<30} {b:>8.3f} {a:>8.3f} {a / b:>13.2f}")
    if args.json is not None:
        record = {"before": args.before, "after": args.after, "rounds": seen, "least": least}
        args.json.write_text(json.dumps(record, indent=2), encoding="utf-8")


if __name__ == "__main__":
    main()
