"""How much of ``delibctl robustness``'s work repeats the base study's: per variant, the trials
it simulated and how many of them are stored exactly as the base study's same batch stored them.

A variant's run ``<study>~<key>:<batch>/<run>`` is compared with the base's ``<study>:<batch>/<run>``
on every stored result column of its trials and samples (what ``db fingerprint`` digests, names
and compute times aside). Identical here is an observation, not an identity key: a batch whose
computation does not read the variant's setting is identical by construction (e.g. training
and the fixed selectors under ``learning.tolerance``), one that reads it may still come out
equal by chance (e.g. a fixed arm whose time is its budget under ``time_model = "used"``).

Run:  delibctl --db S.db reproduce --quick && delibctl --db S.db robustness --study quick-s1
      python benchmarks/robustness_identical.py S.db quick-s1
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import sqlite3

TRIALS = ("SELECT trial_index, seed, outcome, duration_s, steps, extra_steps, modelled_ms, cycles, touched, "
          "goal_bound, reachable FROM trials WHERE run_id = ? ORDER BY trial_index")
SAMPLES = ("SELECT t.trial_index, s.cycle, s.problem_class, s.process, s.budget_ms, s.error, s.reward, s.modelled_ms, "
           "s.exploration, s.acted FROM samples s JOIN trials t ON t.id = s.trial_id WHERE t.run_id = ? "
           "ORDER BY t.trial_index, s.id")


def content(con: sqlite3.Connection, run_id: int) -> str:
    h = hashlib.sha256()
    for sql in (TRIALS, SAMPLES):
        for row in con.execute(sql, (run_id,)):
            h.update(repr(row).encode())
    return h.hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("db")
    ap.add_argument("study")
    args = ap.parse_args()
    con = sqlite3.connect(args.db)
    runs = {name: (rid, n) for rid, name, n in con.execute(
        "SELECT r.id, r.name, count(t.id) FROM runs r LEFT JOIN trials t ON t.run_id = r.id GROUP BY r.id")}
    per: dict[str, collections.Counter[tuple[str, bool]]] = collections.defaultdict(collections.Counter)
    for name, (rid, n) in sorted(runs.items()):
        study, _, rest = name.partition(":")
        base, sep, key = study.partition("~")
        if not sep or base != args.study:
            continue
        twin = runs.get(f"{base}:{rest}")
        per[key][(rest.split("/")[0], twin is not None and content(con, twin[0]) == content(con, rid))] += n
    print(f"{'variant':<18} {'trials simulated':>17} {'identical to the base':>22}  batches all identical")
    total = same_total = 0
    for key, counts in per.items():
        same = sum(n for (_, s), n in counts.items() if s)
        whole = sorted(b for b in {b for b, _ in counts} if counts[(b, False)] == 0)
        total, same_total = total + sum(counts.values()), same_total + same
        print(f"{key:<18} {sum(counts.values()):>17} {same:>22}  {', '.join(whole) or '-'}")
    print(f"{'all':<18} {total:>17} {same_total:>22}")


if __name__ == "__main__":
    main()
