"""The paper's claims (section V) and issue 26's against the fixed arms, each tested with the
statistic that fits it: pure, from a study's selector summaries, ceiling, Figure 10 blocks
and virtual best. experiments/study.py puts them in a study's summary."""

from __future__ import annotations

import math
from typing import Any

from delibctl.deliberation import PROCESS_NAMES
from delibctl.experiments.analysis import (
    HOLDS,
    MIN_RUNS,
    SIGNIFICANCE,
    BlockRMS,
    Ceiling,
    SelectorSummary,
    VirtualBest,
    beats_verdict,
    holds_of,
    not_worse_verdict,
    one_sided_paired_test,
    paired,
    too_few_runs,
)

PAPER_SELECTORS = ("coordinated", *PROCESS_NAMES, "random")  # the paper's five (section V)


def finite_or_none(v: float | None) -> float | None:
    """A number as JSON can say it: None for a NaN or infinity (and for None)."""
    return None if v is None or not math.isfinite(v) else v


def _claim(claim: str, verdict: str, p: float | None, estimate: float | None, unit: str, evidence: str,
           paper: str) -> dict[str, Any]:
    """One claim's record; ``unit`` says what ``estimate`` is ("points", "ratio" or "m")."""
    finite = finite_or_none  # JSON has no NaN
    return {"claim": claim, "holds": holds_of(verdict),
            "verdict": verdict, "p": finite(p), "estimate": finite(estimate), "unit": unit, "evidence": evidence,
            "paper": paper}


def _vs(a: str, x: list[float], b: str, y: list[float], fmt: str = ".1f", unit: str = "%") -> str:
    """"a 61.0% vs b 55.0%, 20 paired runs": the means the test compared."""
    mean = lambda v: sum(v) / len(v) if v else math.nan
    return f"{a} {mean(x):{fmt}}{unit} vs {b} {mean(y):{fmt}}{unit}, {len(x)} paired run{'s' if len(x) != 1 else ''}"


def _paired_interceptions(a: SelectorSummary, b: SelectorSummary) -> tuple[list[float], list[float]]:
    return paired(a.per_run_interceptions, b.per_run_interceptions)


def _control_claims(s: dict[str, SelectorSummary], c: SelectorSummary) -> list[dict[str, Any]]:
    """Coordinated against the fixed controls: not worse than always-quantitative, better than
    always-binary and than random selection."""
    out: list[dict[str, Any]] = []
    if "quantitative" in s:
        q = s["quantitative"]
        x, y = _paired_interceptions(c, q)
        d = _mean_diff(x, y)
        p = one_sided_paired_test(x, y, "less")
        out.append(_claim("coordinated is not significantly worse than always-quantitative in interceptions",
                          not_worse_verdict(p, d < 0, len(x)), p, d, "points",
                          f"{_vs('coordinated', x, 'quantitative', y)}; tested: coordinated < quantitative"
                          + _short(d < 0, p),
                          "70% vs quantitative, difference not significant"))
    for control, text in (("binary", "coordinated beats always-binary"), ("random", "coordinated beats random selection")):
        if control in s:
            x, y = _paired_interceptions(c, s[control])
            d = _mean_diff(x, y)
            p = one_sided_paired_test(x, y, "greater")
            out.append(_claim(text, beats_verdict(p, d, len(x)), p, d, "points",
                              f"{_vs('coordinated', x, control, y)}; tested: coordinated > {control}",
                              "coordinated highest (Figure 11)"))
    return out


def _time_claim(c: SelectorSummary, q: SelectorSummary) -> dict[str, Any]:
    """Coordinated's reasoning time against always-quantitative's (Figure 12)."""
    x, y = paired(c.per_run_ms, q.per_run_ms)
    ratio = sum(x) / sum(y) if x and sum(y) > 0 else math.nan
    p = one_sided_paired_test(x, y, "less", ratio=0.5)
    # A "beats" claim in form (c below half of q); a ratio of exactly 0.5 points the claimed way.
    verdict = beats_verdict(p, 1.0 if ratio <= 0.5 else -1.0, len(x),
                            not_significant="at most 50%, not significant")
    return _claim("coordinated's reasoning time is at most 50% of always-quantitative's", verdict, p, ratio, "ratio",
                  f"{_vs('coordinated', x, 'quantitative', y, ',.0f', ' ms / 100 trials')}; "
                  "tested: coordinated < 0.5 x quantitative", "almost half (Figure 12)")


def _near_perfect_claim(c: SelectorSummary, perfect: SelectorSummary) -> dict[str, Any]:
    """How close coordinated comes to perfect prediction (not a claim of the paper's)."""
    x, y = _paired_interceptions(c, perfect)
    share = sum(x) / sum(y) if x and sum(y) > 0 else math.nan
    p = one_sided_paired_test(x, y, "less", ratio=0.9)
    return _claim("coordinated reaches at least 90% of perfect's interceptions",
                  not_worse_verdict(p, share < 0.9, len(x)), p, share, "ratio",
                  f"{_vs('coordinated', x, 'perfect', y)}; tested: coordinated < 0.9 x perfect"
                  + _short(share < 0.9, p),
                  "(not in the paper: how close to perfect prediction)")


def _ceiling_claim(perfect: SelectorSummary, ceiling: Ceiling | None) -> dict[str, Any]:
    """How close perfect prediction, with our planner, comes to the reachability ceiling."""
    text = "perfect is within 5 points of the reachability ceiling"
    paper = "(not in the paper: how much our planner leaves on the table)"
    if ceiling is None:
        return _claim(text, "not recorded (no reachability in the store)", None, None, "points",
                      "the trials do not record whether the ball was proven out of reach", paper)
    x, y = paired(perfect.per_run_interceptions, ceiling.per_run)
    d = _mean_diff(x, y)
    p = one_sided_paired_test(x, y, "less", margin=-5.0)
    return _claim(text, not_worse_verdict(p, d < -5, len(x)), p, d, "points",
                  f"{_vs('perfect', x, 'ceiling', y)}; tested: perfect < ceiling - 5 points"
                  + _short(d < -5, p), paper)


def _ranking_claim(s: dict[str, SelectorSummary], c: SelectorSummary) -> dict[str, Any] | None:
    """Whether coordinated ranks first among the paper's selectors (None: fewer than two ran)."""
    ranked = sorted((n for n in PAPER_SELECTORS if n in s), key=lambda n: -s[n].interceptions.mean)
    if len(ranked) < 2:
        return None
    text = "coordinated has the highest interceptions of the paper's selectors"
    if ranked[0] != "coordinated":
        best = ranked[0]
        d = c.interceptions.mean - s[best].interceptions.mean
        # A ranking on too few runs is no more evidence of failure than of success.
        runs = len(paired(c.per_run_interceptions, s[best].per_run_interceptions)[0])
        verdict = f"fails ({best} is higher)" if runs >= MIN_RUNS else too_few_runs(runs)
        return _claim(text, verdict, None, d, "points",
                      f"coordinated {c.interceptions.mean:.1f}%, {best} {s[best].interceptions.mean:.1f}%", "70%")
    runner_up = ranked[1]
    x, y = _paired_interceptions(c, s[runner_up])
    d = _mean_diff(x, y)
    p = one_sided_paired_test(x, y, "greater")
    verdict = beats_verdict(p, d, len(x), not_significant="highest, not significant")
    if verdict == "fails":
        verdict = f"fails (tied with {runner_up})"
    return _claim(text, verdict, p, d, "points",
                  f"{_vs('coordinated', x, runner_up, y)} (the runner-up); tested: coordinated > {runner_up}",
                  "70%")


def _rms_claims(rms: list[BlockRMS]) -> list[dict[str, Any]]:
    """Experiment 1: each process's RMS falls from its first block to its last."""
    out: list[dict[str, Any]] = []
    by_process: dict[str, dict[int, tuple[float, int]]] = {}
    for b in rms:
        if math.isfinite(b.rms):
            acc = by_process.setdefault(b.process, {})
            s2, n = acc.get(b.block, (0.0, 0))
            acc[b.block] = (s2 + b.rms ** 2 * b.samples, n + b.samples)
    for proc, blocks in sorted(by_process.items()):
        if len(blocks) >= 2:
            first, last = min(blocks), max(blocks)
            r0 = math.sqrt(blocks[first][0] / blocks[first][1])
            r1 = math.sqrt(blocks[last][0] / blocks[last][1])
            out.append(_claim(f"experiment 1: the RMS of {proc}'s profiles falls from the first block to the last",
                              HOLDS if r1 < r0 else "fails", None, r1 - r0, "m", f"{r0:.3f} m -> {r1:.3f} m",
                              "converges to between 1 and 2 (Figure 10)"))
    return out


def claims(summary: dict[str, SelectorSummary], ceiling: Ceiling | None, rms: list[BlockRMS],
           vb: VirtualBest | None = None) -> list[dict[str, Any]]:
    """The paper's claims, each tested on this study's paired runs (all replicates' when pooled).

    On fewer than analysis.MIN_RUNS paired runs a claim is "too few runs (n)", untested. Else
    "a beats b": the one-sided paired t-test of a > b at 5%; if not significant, "higher, not
    significant" when the point estimate is a > b, else "fails". "a is not worse than b" fails
    if the one-sided test of a < b is significant at 5%, holds if not and the estimate is on the
    claimed side, and is "not rejected (n runs)" if the estimate falls short, not significantly.
    Thresholds (half the time, 90% of perfect, 5 points) enter the tests as a ratio or margin:
    see analysis.one_sided_paired_test.
    """
    out: list[dict[str, Any]] = []
    s = summary
    c = s.get("coordinated")
    if c is not None:
        out += _control_claims(s, c)
        if vb is not None:
            out += _virtual_best_claims(c, vb)
        if "quantitative" in s:
            out.append(_time_claim(c, s["quantitative"]))
        if "perfect" in s:
            out.append(_near_perfect_claim(c, s["perfect"]))
    if "perfect" in s:
        out.append(_ceiling_claim(s["perfect"], ceiling))
    ranking = _ranking_claim(s, c) if c is not None else None
    if ranking is not None:
        out.append(ranking)
    out += _rms_claims(rms)
    return out


GAP_SHARE = 0.2  # issue 26's target: the coordinator closes at least this share of the SBS -> VBS gap


def _virtual_best_claims(c: SelectorSummary, vb: VirtualBest) -> list[dict[str, Any]]:
    """The coordinator against the single best fixed arm and the virtual best (issue 26)."""
    out = []
    sbs = f"the single best fixed arm ({vb.sbs}, chosen in hindsight from {len(vb.arms)} arms on these scenes)"
    paper = "(not in the paper: the algorithm-selection field's yardsticks, ASlib)"
    x, y = paired(c.per_run_interceptions, vb.per_run_sbs)
    d = _mean_diff(x, y)
    p = one_sided_paired_test(x, y, "greater")
    out.append(_claim(f"coordinated beats {sbs}", beats_verdict(p, d, len(x)), p, d, "points",
                      f"{_vs('coordinated', x, vb.sbs, y)}; tested: coordinated > {vb.sbs}", paper))
    p = one_sided_paired_test(x, y, "less")
    out.append(_claim(f"coordinated is not significantly worse than {sbs}", not_worse_verdict(p, d < 0, len(x)),
                      p, d, "points", f"{_vs('coordinated', x, vb.sbs, y)}; tested: coordinated < {vb.sbs}", paper))
    # Per run r the claim is c_r > sbs_r + share (vbs_r - sbs_r): the share enters the test as
    # the paired value it is measured against.
    keys = sorted(set(c.per_run_interceptions) & set(vb.per_run_sbs) & set(vb.per_run_vbs))
    cx = [c.per_run_interceptions[k] for k in keys]
    mark = [vb.per_run_sbs[k] + GAP_SHARE * (vb.per_run_vbs[k] - vb.per_run_sbs[k]) for k in keys]
    closed = vb.gap_closed(sum(cx) / len(cx)) if cx else math.nan
    p = one_sided_paired_test(cx, mark, "greater")
    out.append(_claim(f"coordinated closes at least {GAP_SHARE:.0%} of the gap from the single best fixed arm to the "
                      "virtual best", beats_verdict(p, closed - GAP_SHARE if math.isfinite(closed) else -1.0, len(cx),
                                                   not_significant=f"at least {GAP_SHARE:.0%}, not significant"),
                      p, closed, "share",
                      f"SBS {vb.sbs} {vb.sbs_pct.mean:.1f}%, VBS {vb.vbs_pct.mean:.1f}%, coordinated "
                      f"{sum(cx) / len(cx) if cx else math.nan:.1f}%, {len(cx)} paired runs; tested: coordinated > "
                      f"SBS + {GAP_SHARE:g} x (VBS - SBS)", paper))
    return out


def _short(below: bool, p: float) -> str:
    """Why a "not worse" claim is only "not rejected": its estimate falls short, not significantly."""
    return "; the estimate falls short of the claim, not significantly" if (
        below and math.isfinite(p) and p >= SIGNIFICANCE) else ""


def _mean_diff(x: list[float], y: list[float]) -> float:
    return (sum(x) - sum(y)) / len(x) if x else math.nan
