"""Off-policy evaluation: what a selector would have scored, estimated from another's log.

A log is an evaluate batch whose acting samples record their propensity (the probability the
logging selector gave the arm it chose; revision 0006). Each acting cycle i is a context (its
problem class c_i), an arm a_i, the logging propensity mu_i and the outcomes of the arm that
acted: its prediction error e_i (m) and modelled time t_i (ms). The target policy pi is the
selector *as it stands before it acts* (its choice probabilities from the profiles: a learning
policy is evaluated frozen at its start), so every estimate is of

    V(pi) = E_c [ sum_a pi(a | c) r(c, a) ]   over the log's contexts, for r = e, t and the
    utility u = -(e + lambda t),

with the estimators of Dudik, Langford & Li (2011):

- **IPW**: mean of w_i r_i, w_i = pi(a_i | c_i) / mu_i (unbiased where mu covers pi);
- **SNIPW**: sum w_i r_i / sum w_i (self-normalised: biased, much less variance);
- **DR**: mean of sum_a pi(a | c_i) q(c_i, a) + w_i (r_i - q(c_i, a_i)), with the reward model q
  the learnt profiles (Q per class, pooled fallback) for the error and the arm's mean logged
  time for the time: unbiased if either the propensities or the model are right.

Where the log scored every arm each cycle (``evaluate --score-all-arms``), the exact value on the
log's contexts is also given (**full information**: sum_a pi(a | c_i) r_i(a)), the truth the
three estimate. Intervals: percentile bootstrap over trials (the cycles of a trial are not
independent), the same resamples for every estimator. Pure: arrays in, numbers out.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from delibctl.coordination.profiles import Arm, ProfileTable
from delibctl.experiments.analysis import Interval

ESTIMATORS = ("IPW", "SNIPW", "DR")
MEASURES = ("error_m", "modelled_ms", "utility")
BOOTSTRAP = 2000


@dataclass(frozen=True)
class Log:
    """The acting cycles of a log, as arrays (one entry per cycle)."""

    trial: np.ndarray  # a trial's id (the bootstrap's cluster)
    problem_class: np.ndarray
    arm: np.ndarray  # index into ``arms``
    propensity: np.ndarray
    error: np.ndarray
    modelled_ms: np.ndarray
    arms: tuple[Arm, ...]
    # Full information (None unless every arm was scored): per cycle, per arm, error and time.
    all_error: np.ndarray | None = None
    all_ms: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.trial)


def log_from_samples(samples: np.ndarray) -> Log:
    """The acting cycles of ``samples`` (``ExperienceStore.samples_for_runs``); ValueError if
    an acting sample has no propensity (recorded before revision 0006)."""
    acting = samples[samples["acted"]]
    if len(acting) == 0:
        raise ValueError("the log has no acting samples")
    if np.isnan(acting["propensity"]).any():
        raise ValueError("the log's samples were stored without propensities (before revision 0006): "
                         "off-policy evaluation needs a log recorded by this version")
    arms = tuple(sorted({(str(d), float(t)) for d, t in zip(samples["process"], samples["budget_ms"])},
                        key=lambda a: (a[1], a[0])))
    index = {a: i for i, a in enumerate(arms)}
    trial = acting["run_id"] * 1_000_000 + acting["trial_index"]
    arm = np.array([index[(str(d), float(t))] for d, t in zip(acting["process"], acting["budget_ms"])])
    all_error = all_ms = None
    per_cycle = len(samples) / len(acting)
    if per_cycle == len(arms):  # every arm scored each cycle: the full information
        keys = samples["run_id"] * 1_000_000_000 + samples["trial_index"] * 1000 + samples["cycle"]
        order = np.unique(keys, return_inverse=True)[1]
        all_error = np.full((order.max() + 1, len(arms)), np.nan)
        all_ms = np.full_like(all_error, np.nan)
        cols = np.array([index[(str(d), float(t))] for d, t in zip(samples["process"], samples["budget_ms"])])
        all_error[order, cols] = samples["error"]
        all_ms[order, cols] = samples["modelled_ms"]
        acting_keys = acting["run_id"] * 1_000_000_000 + acting["trial_index"] * 1000 + acting["cycle"]
        rows = np.searchsorted(np.unique(keys), acting_keys)
        all_error, all_ms = all_error[rows], all_ms[rows]
        if np.isnan(all_error).any():
            all_error = all_ms = None  # not every arm in every cycle after all
    return Log(trial, acting["problem_class"].astype(int), arm, acting["propensity"].astype(float),
               acting["error"].astype(float), acting["modelled_ms"].astype(float), arms, all_error, all_ms)


def target_matrix(log: Log, probabilities: Callable[[int], Mapping[Arm, float]]) -> np.ndarray:
    """pi(a | c_i) for every cycle and arm (rows sum to 1); an arm the target names that the
    log never had is an error (the log cannot say anything about it)."""
    index = {a: i for i, a in enumerate(log.arms)}
    cache: dict[int, np.ndarray] = {}
    out = np.empty((len(log), len(log.arms)))
    for i, c in enumerate(log.problem_class):
        row = cache.get(int(c))
        if row is None:
            row = np.zeros(len(log.arms))
            for arm, p in probabilities(int(c)).items():
                if arm not in index:
                    raise ValueError(f"the target policy chooses {arm[0]} at {arm[1]:g} ms, which the log never ran")
                row[index[arm]] += p
            cache[int(c)] = row
        out[i] = row
    return out


def reward_model(log: Log, profiles: ProfileTable) -> tuple[np.ndarray, np.ndarray]:
    """q(c_i, a) for the error (the profiles' Q, pooled where the class lacks the arm, else the
    arm's mean logged error) and for the time (the arm's mean logged time, else its budget)."""
    q_error = np.empty((len(log), len(log.arms)))
    q_ms = np.empty_like(q_error)
    for k, (d, t) in enumerate(log.arms):
        chosen = log.arm == k
        mean_error = float(log.error[chosen].mean()) if chosen.any() else float(log.error.mean())
        q_ms[:, k] = float(log.modelled_ms[chosen].mean()) if chosen.any() else t
        pooled = profiles.pooled((d, t))
        by_class: dict[int, float] = {}
        for i, c in enumerate(log.problem_class):
            value = by_class.get(int(c))
            if value is None:
                own = profiles.get((int(c), d, t))
                value = own.q if own.count else (pooled.q if pooled.count else mean_error)
                by_class[int(c)] = value
            q_error[i, k] = value
    return q_error, q_ms


def _estimates(w: np.ndarray, r: np.ndarray, pi: np.ndarray, q: np.ndarray, q_logged: np.ndarray,
               idx: np.ndarray) -> dict[str, float]:
    w, r, pi, q, q_logged = w[idx], r[idx], pi[idx], q[idx], q_logged[idx]
    total = w.sum()
    return {
        "IPW": float(np.mean(w * r)),
        "SNIPW": float(np.sum(w * r) / total) if total > 0 else math.nan,
        "DR": float(np.mean(np.sum(pi * q, axis=1) + w * (r - q_logged))),
    }


def evaluate(log: Log, pi: np.ndarray, profiles: ProfileTable, lam: float, *, seed: int = 0,
             resamples: int = BOOTSTRAP) -> dict[str, object]:
    """Every estimator of every measure, with percentile-bootstrap 95% intervals over trials."""
    n = len(log)
    rows = np.arange(n)
    w = pi[rows, log.arm] / log.propensity
    q_error, q_ms = reward_model(log, profiles)
    rewards = {"error_m": (log.error, q_error), "modelled_ms": (log.modelled_ms, q_ms),
               "utility": (-(log.error + lam * log.modelled_ms), -(q_error + lam * q_ms))}
    # The clusters: resample whole trials, the same draws for every estimator and measure.
    trials, inverse = np.unique(log.trial, return_inverse=True)
    members = [np.flatnonzero(inverse == k) for k in range(len(trials))]
    rng = np.random.default_rng(seed)
    draws = [np.concatenate([members[j] for j in rng.integers(len(trials), size=len(trials))])
             for _ in range(resamples)]
    by_measure: dict[str, dict[str, object]] = {}
    for measure, (r, q) in rewards.items():
        q_logged = q[rows, log.arm]
        point = _estimates(w, r, pi, q, q_logged, rows)
        boot = [_estimates(w, r, pi, q, q_logged, idx) for idx in draws]
        by_measure[measure] = {name: Interval(point[name], *_percentiles([b[name] for b in boot])).as_dict()
                               for name in ESTIMATORS}
    if log.all_error is not None and log.all_ms is not None:
        full = {"error_m": log.all_error, "modelled_ms": log.all_ms, "utility": -(log.all_error + lam * log.all_ms)}
        for measure, values in full.items():
            per_cycle = np.sum(pi * values, axis=1)
            means = [float(per_cycle[idx].mean()) for idx in draws]
            interval = Interval(float(per_cycle.mean()), *_percentiles(means))
            by_measure[measure]["full information"] = interval.as_dict()
    out: dict[str, object] = dict(by_measure)
    ess = float(w.sum() ** 2 / np.sum(w * w)) if np.any(w > 0) else 0.0
    out["cycles"] = n
    out["trials"] = len(trials)
    out["effective_sample_size"] = ess
    out["matched_share"] = float(np.mean(pi[rows, log.arm] > 0))
    return out


def on_policy(log: Log, lam: float, *, seed: int = 0, resamples: int = BOOTSTRAP) -> dict[str, dict[str, float]]:
    """A policy's own run as the same kind of number: the mean per acting cycle of each measure,
    with the same bootstrap over trials."""
    trials, inverse = np.unique(log.trial, return_inverse=True)
    members = [np.flatnonzero(inverse == k) for k in range(len(trials))]
    rng = np.random.default_rng(seed)
    draws = [np.concatenate([members[j] for j in rng.integers(len(trials), size=len(trials))])
             for _ in range(resamples)]
    values = {"error_m": log.error, "modelled_ms": log.modelled_ms, "utility": -(log.error + lam * log.modelled_ms)}
    return {m: Interval(float(v.mean()), *_percentiles([float(v[idx].mean()) for idx in draws])).as_dict()
            for m, v in values.items()}


def _percentiles(values: Sequence[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return math.nan, math.nan
    lo, hi = np.percentile(a, [2.5, 97.5])
    return float(lo), float(hi)
