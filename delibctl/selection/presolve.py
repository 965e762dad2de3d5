"""A pre-solving schedule: one algorithm (or two, one after the other) run for a short budget
before the features are computed.

The OASC practice (Lindauer, van Rijn and Kotthoff, "The algorithm selection competitions 2015 and
2017", AIJ 2019): a selector may put a *pre-solver* ahead of its choice. On an instance the
pre-solver ``a0`` runs for ``budget`` seconds; if it solves the instance in that time, that is the
instance's time, and no feature is computed. Otherwise the budget is spent, the features are
computed and the selector's algorithm runs in the time left (from scratch, even when it is
``a0``). Scored as the OASC validator scores a schedule: the time used is summed entry by entry,
an instance is solved by the first entry that solves it within its budget and within the cutoff,
and one that is not solved in the cutoff costs PAR10. With ``entries=2`` a schedule may hold two
pre-solvers (aspeed's and ASAP's idea, as a small search), each from the same budget grid and
together within the largest budget, so that the time spent before the features stays as bounded.

What a selector pays after a spent budget (``after[b]``, instances x algorithms: the budget, the
features and the algorithm, PAR10 beyond the cutoff) is the scenario's to compute; this module
only searches and scores. The pre-solver and its budget are chosen on the training instances
alone, against the selector's *held-out* choices there (a choice made by a model that did not
see the instance), so that the search sees the selector's real mistakes on easy instances, which
a pre-solver repairs, rather than a fitted model's near-perfect choices on its own training rows.
Pure: arrays in, arrays out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# The budgets tried, as fractions of the largest (``--presolve-budget`` x the cutoff); fixed before
# any scenario was scored with a pre-solver, a log-spaced grid of 7 like the grids of auto's learners.
BUDGET_STEPS = (0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0)


@dataclass(frozen=True)
class Presolver:
    """``algorithm`` (an index) run for ``budget`` seconds ahead of the selector, then each of
    ``then`` (algorithm, budget) in turn; ``algorithm`` None: no pre-solver (the selector alone)."""

    algorithm: int | None
    budget: float
    then: tuple[tuple[int, float], ...] = ()

    @property
    def entries(self) -> tuple[tuple[int, float], ...]:
        return () if self.algorithm is None else ((self.algorithm, self.budget), *self.then)

    @property
    def spent(self) -> float:
        """The time every entry's budget adds up to (the same float as ``offsets``' a + b)."""
        return float(sum(b for _, b in self.entries))

    def name(self, algorithms: tuple[str, ...]) -> str:
        return " + ".join(f"{algorithms[a]}@{b:.4g}s" for a, b in self.entries) or "none"


NONE = Presolver(None, 0.0)


def check_budget(largest: float) -> None:
    """``--presolve-budget`` is a fraction of the cutoff, above 0 and below 1."""
    if not 0 < largest < 1:  # also refuses NaN
        raise ValueError(f"--presolve-budget: must be above 0 and below 1 (a fraction of the cutoff), got {largest:g}")


def check_pick(pick: str) -> None:
    if pick not in PICKS:
        raise ValueError(f"--presolve-pick: unknown {pick!r} ({', '.join(PICKS)})")


def budgets(cutoff: float, largest: float) -> tuple[float, ...]:
    """The budgets tried, in seconds: ``BUDGET_STEPS`` of ``largest`` x ``cutoff``."""
    return tuple(step * largest * cutoff for step in BUDGET_STEPS)


ENTRIES = (1, 2)  # pre-solvers a schedule may hold (--presolvers)
# What --presolvers is unless told: 2, adopted by the rule committed before its run (docs/aslib.md,
# sixth round: higher than one pre-solver at all five seeds, paired p < 0.001, BNSL as fast).
# The search primitives below (offsets, choose, Schedules) default to one entry; the scenario's
# setup and evaluate default to this.
DEFAULT_ENTRIES = 2


def check_entries(entries: int) -> None:
    if entries not in ENTRIES:
        raise ValueError(f"--presolvers: a schedule holds 1 or 2 pre-solvers, got {entries}")


def pairs(budget_s: tuple[float, ...]) -> list[tuple[float, float]]:
    """The two budgets of a two-entry schedule: any two of the grid that add up to no more than
    its largest (the whole schedule spends no more than one pre-solver may), in the order tried:
    the smaller total first, then the smaller first budget."""
    top = budget_s[-1] * (1 + 1e-9)
    found = [(a, b) for a in budget_s for b in budget_s if a + b <= top]
    return sorted(found, key=lambda p: (p[0] + p[1], p[0]))


def offsets(budget_s: tuple[float, ...], entries: int = 1) -> tuple[float, ...]:
    """Every time a schedule of up to ``entries`` pre-solvers may have spent when the features
    start, in the order ``after`` matrices are given for them: the budgets, then the pairs' totals."""
    check_entries(entries)
    if entries == 1:
        return tuple(budget_s)
    extra = [a + b for a, b in pairs(budget_s)]
    return tuple(budget_s) + tuple(dict.fromkeys(t for t in extra if t not in budget_s))


def afters_by_spent(afters: tuple[np.ndarray, ...], budget_s: tuple[float, ...], entries: int) -> dict[float, np.ndarray]:
    """The ``after`` matrices (given for ``offsets(budget_s, entries)``) by the time spent before
    them, as ``Presolver.spent`` names it."""
    return dict(zip(offsets(budget_s, entries), afters))


def schedule_loss(loss: np.ndarray, after: np.ndarray, plain: np.ndarray, chosen: np.ndarray,
                  pre: Presolver) -> np.ndarray:
    """Per row, what the schedule costs: the pre-solver's time where it solves the row within its
    budget, else ``after`` (the spent budget, the features, the chosen algorithm) of the chosen
    arm. ``loss`` is the uncharged loss (a run's time, PAR10 where it failed; the mean of its
    runs where it was run more than once, as the scenario's loss matrix averages them); ``plain``
    what the chosen arm costs with no pre-solver, used when ``pre`` is NONE."""
    rows = np.arange(len(chosen))
    if pre.algorithm is None:
        return plain[rows, chosen]
    out = after[rows, chosen]  # no entry solved it: every budget spent, then the features and the choice
    starts = [0.0, *np.cumsum([b for _, b in pre.entries])[:-1]]
    for (a, b), start in reversed(list(zip(pre.entries, starts))):  # the earliest entry that solves it
        own = loss[:, a]
        out = np.where(own <= b, start + own, out)
    return out


def solved_by(loss: np.ndarray, pre: Presolver) -> np.ndarray:
    """Which rows one of the schedule's pre-solvers solves within its budget."""
    solved = np.zeros(len(loss), dtype=bool)
    for a, b in pre.entries:
        solved |= loss[:, a] <= b
    return solved


PICKS = ("best", "1se")  # the lowest mean loss, or the least within one standard error of it
# What --presolve uses unless told: ``best``, the rule fixed before any run. ``1se`` was measured
# after it (docs/aslib.md, fifth round): better for ensemble and auto, worse for three other learners.
DEFAULT_PICK = "best"


def choose(loss: np.ndarray, afters: tuple[np.ndarray, ...], plain: np.ndarray, budget_s: tuple[float, ...],
           chosen: np.ndarray, pick: str = "best", entries: int = 1) -> tuple[Presolver, float]:
    """The pre-solver and budget with the lowest mean schedule loss over these rows, given the
    selector's (held-out) choices ``chosen``, and that mean; NONE when none is lower than the
    selector alone. ``afters`` are given for ``offsets(budget_s, entries)``. Ties go to no
    pre-solver, then the smaller budget, then the earlier algorithm (then, with ``entries=2``, to
    one pre-solver, then the pairs of ``pairs``' order, the earlier algorithms first): the least
    that does as well. ``pick="1se"``: the least in that order whose mean is within one standard
    error of the lowest's (the standard error of their paired per-row difference; Breiman et
    al.'s one-standard-error rule, as ``auto --param pick=1se``), so a pre-solver is put ahead
    only where its gain over doing less is clear of the rows' noise."""
    check_pick(pick)
    after_of = afters_by_spent(afters, budget_s, entries)

    def after(p: Presolver) -> np.ndarray:
        return plain if p.algorithm is None else after_of[p.spent]

    k, n = loss.shape[1], len(chosen)
    options = [NONE] + [Presolver(a, b) for b in budget_s for a in range(k)]
    means = [float(schedule_loss(loss, after(p), plain, chosen, p).mean()) for p in options]
    if entries == 2:  # every pair at once over the second algorithm: (rows, k) per first entry
        rows = np.arange(n)
        for b1, b2 in pairs(budget_s):
            rest = after_of[b1 + b2][rows, chosen][:, None]
            second = np.where(loss <= b2, b1 + loss, rest)
            for a1 in range(k):
                first = loss[:, a1][:, None]
                pair = np.where(first <= b1, first, second).mean(axis=0)
                for a2 in range(k):
                    if a2 != a1:
                        options.append(Presolver(a1, b1, ((a2, b2),)))
                        means.append(float(pair[a2]))
    best = 0
    for i, mean in enumerate(means):
        if mean < means[best] - 1e-9 * max(1.0, abs(means[best])):
            best = i
    if pick == "1se" and n > 1:
        top = schedule_loss(loss, after(options[best]), plain, chosen, options[best])
        for i in range(best):
            diff = schedule_loss(loss, after(options[i]), plain, chosen, options[i]) - top
            if means[i] <= means[best] + float(diff.std(ddof=1)) / np.sqrt(len(diff)):
                best = i
                break
    return options[best], means[best]


@dataclass(frozen=True)
class Schedules:
    """What the pre-solving search needs on a set of training rows: the uncharged loss (a
    pre-solver's own time, PAR10 where it fails), what every algorithm costs after each budget
    is spent (``afters``), and the budgets."""

    loss: np.ndarray
    afters: tuple[np.ndarray, ...]  # for offsets(budgets, entries)
    budgets: tuple[float, ...]
    pick: str = "best"  # choose's rule
    entries: int = 1  # pre-solvers a schedule may hold

    def tiled(self, times: int) -> Schedules:
        """The same rows ``times`` over (an inner cross-validation's repeated splits, one after
        the other)."""
        if times == 1:
            return self
        return Schedules(np.tile(self.loss, (times, 1)), tuple(np.tile(a, (times, 1)) for a in self.afters),
                         self.budgets, self.pick, self.entries)

    def best(self, plain: np.ndarray, chosen: np.ndarray) -> tuple[Presolver, float]:
        """``choose`` on these rows: the best pre-solver ahead of ``chosen``, and its mean loss."""
        return choose(self.loss, self.afters, plain, self.budgets, chosen, self.pick, self.entries)
