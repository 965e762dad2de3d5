"""The config a command runs with: a file or the paper's defaults, with the command line's overrides."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from delibctl.config import Config


def load_config(path: Path | None, **overrides: dict[str, Any]) -> "Config":
    """The config file (or the built-in paper defaults) with command-line overrides applied."""
    from delibctl import config as cfgmod

    cfg = cfgmod.load(path) if path is not None else cfgmod.DEFAULT
    data = cfg.to_dict()
    changed = False
    for section, values in overrides.items():
        for key, value in values.items():
            if value is not None:
                data[section][key] = value
                changed = True
    return cfgmod.from_mapping(data) if changed else cfg


def config_difference(a: "Config", b: "Config") -> str | None:
    """The first setting (``section.key: a vs b``) in which two configs differ; None if equal."""
    da, db = a.to_dict(), b.to_dict()
    for section in sorted(set(da) | set(db)):
        sa, sb = da.get(section, {}), db.get(section, {})
        for key in sorted(set(sa) | set(sb)):
            if sa.get(key) != sb.get(key):
                return f"{section}.{key}: {sa.get(key)!r} vs {sb.get(key)!r}"
    return None
