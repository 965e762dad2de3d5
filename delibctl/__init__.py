"""delibctl: learn which way to think — deliberative coordination for a goalie robot.

An implementation of Ulam, "The Coordination of Deliberative Reasoning in a Mobile Robot":
a goalie picks, every 200 ms, one of three ball predictors and a time budget from learned
process profiles Q(class, process, budget).
"""

from delibctl.version import __version__


# The Python API (docs/api.md), loaded on first use so that `import delibctl` stays light.
_API = ("open_store", "load_config", "studies", "runs", "trials", "samples", "profiles", "summary", "compare",
        "report", "run_trial", "train", "evaluate", "register_process", "register_selector", "process_names",
        "selector_names")


def __getattr__(name: str) -> object:
    if name in _API:
        from delibctl import api

        return getattr(api, name)
    raise AttributeError(f"module 'delibctl' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_API])
