"""The wheel carries every part of the package: pyproject.toml lists its packages by hand
(the migrations folder is mapped in), so a new sub-package left off the list installs
without it, and ``delibctl`` then fails on import outside the source tree (pytest run from
the checkout imports the source tree and would not notice)."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_sub_package_is_in_the_wheel() -> None:
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]["packages"])
    on_disk = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for init in (ROOT / "delibctl").rglob("__init__.py")
        if "__pycache__" not in init.parts
    }
    assert on_disk - listed == set(), "sub-packages missing from pyproject.toml's packages"
