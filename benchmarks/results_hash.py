"""A fingerprint of stored results, to prove an optimisation changed nothing.

Runs a fixed set of small batches through the CLI into a fresh database and hashes every stored
trial, sample, profile and snapshot entry (all columns but row ids and ``wall_ms``, the real
compute time, which differs run to run). Run it before and after a change: the digests must be
identical.

    python benchmarks/results_hash.py [--workers 1] [--json]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# (label, CLI arguments after --db)
BATCHES: tuple[tuple[str, list[str]], ...] = (
    ("evaluate-quantitative", ["evaluate", "--selector", "quantitative", "--runs", "1", "--trials", "30", "--seed", "1"]),
    ("train", ["train", "--process", "all", "--trials", "12", "--profiles", "p", "--seed", "1", "--config", "{blocks}"]),
    ("evaluate-coordinated", ["evaluate", "--selector", "coordinated", "--profiles", "p", "--runs", "2", "--trials", "10", "--seed", "1"]),
    ("evaluate-random", ["evaluate", "--selector", "random", "--runs", "1", "--trials", "10", "--seed", "2"]),
    ("evaluate-oracle", ["evaluate", "--selector", "oracle", "--runs", "1", "--trials", "6", "--seed", "3"]),
    ("evaluate-perfect", ["evaluate", "--selector", "perfect", "--runs", "1", "--trials", "6", "--seed", "3"]),
    ("evaluate-learn", ["evaluate", "--selector", "coordinated", "--profiles", "p", "--learn", "--runs", "1", "--trials", "8", "--seed", "4"]),
)

# The tables this script has always digested (delibctl.store.fingerprint also has the runs).
TABLES = ("trials", "samples", "profiles", "snapshots")


def fingerprint(db: Path, workers: int) -> dict[str, str]:
    from typer.testing import CliRunner

    from delibctl.cli.app import app

    runner = CliRunner()
    blocks = db.parent / "blocks.toml"  # a profile snapshot every 6 trials, so snapshots are hashed too
    # Without the early checkpoints (added later): the digest stays the one recorded in
    # docs/performance.md, so an optimisation is still checked against it.
    blocks.write_text("[experiment]\nblock_trials = 6\nearly_checkpoints = []\n", encoding="utf-8")
    for label, args in BATCHES:
        args = [a.replace("{blocks}", str(blocks)) for a in args]
        res = runner.invoke(app, ["--db", str(db), *args, "--workers", str(workers), "--json"])
        if res.exit_code != 0:
            raise SystemExit(f"{label} failed: {res.output}\n{res.exception!r}")
    from delibctl.store import Store
    from delibctl.store.fingerprint import digest_rows

    with Store.open(f"sqlite:///{db}", create=False) as store:
        results = store.stored_results()
    out = {name: digest_rows(results[name]) for name in TABLES}
    out["counts"] = json.dumps({"trials": len(results["trials"]), "samples": len(results["samples"]),
                                "profiles": len(results["profiles"]), "snapshot_entries": len(results["snapshots"])})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        fp = fingerprint(Path(d) / "hash.db", args.workers)
    if args.json:
        print(json.dumps(fp, indent=2, sort_keys=True))
        return
    for k, v in fp.items():
        print(f"{k:<10} {v}")
    print(f"{'all':<10} {hashlib.sha256(json.dumps(fp, sort_keys=True).encode()).hexdigest()}")


if __name__ == "__main__":
    main()
