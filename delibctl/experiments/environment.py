"""Where a run runs (issue 28): the source's commit, the library versions, the host.

Gathered once per process, here in the experiments' shell (it runs ``git`` and reads the
installed packages' metadata), and handed to the store with each new run
(``create_run(provenance=...)``); ``runs show`` prints it. Never part of ``db fingerprint``:
results must digest equally on every host and commit.
"""

from __future__ import annotations

import functools
import platform
import socket
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

GIT_TIMEOUT_S = 5.0
_LIBRARIES = {"pymunk": "pymunk", "numpy": "numpy", "sqlalchemy": "SQLAlchemy"}


def _git(where: Path, *args: str) -> str | None:
    """``git -C where args`` printed, or None (no git, not a checkout, a failure, too slow)."""
    try:
        done = subprocess.run(["git", "-C", str(where), *args], capture_output=True, text=True,
                              timeout=GIT_TIMEOUT_S, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def source_commit(package_dir: Path) -> tuple[str | None, bool | None]:
    """(commit, dirty) of the checkout ``package_dir`` was installed from (an editable
    install), (None, None) when it is no delibctl checkout (a wheel, no git)."""
    top = _git(package_dir, "rev-parse", "--show-toplevel")
    if top is None or not (Path(top) / "pyproject.toml").is_file() or package_dir.parent != Path(top).resolve():
        return None, None  # in some other repository (a venv inside one), or not in any
    commit = _git(package_dir, "rev-parse", "HEAD")
    if commit is None:
        return None, None
    status = _git(package_dir, "status", "--porcelain", "--untracked-files=no")
    return commit, None if status is None else bool(status)


def vcs_commit(direct_url: dict[str, Any]) -> str | None:
    """The commit pip recorded for an install straight from a repository (``pip install
    git+URL@REV``: PEP 610's ``direct_url.json``, ``vcs_info.commit_id``); None for any other
    install (a wheel, a folder: what that folder's checkout held then is not recorded)."""
    commit = (direct_url.get("vcs_info") or {}).get("commit_id")
    return commit if isinstance(commit, str) and commit else None


def installed_commit() -> str | None:
    """vcs_commit of the installed delibctl's ``direct_url.json``, when pip wrote one."""
    import json

    try:
        text = metadata.distribution("delibctl").read_text("direct_url.json")
        return vcs_commit(json.loads(text)) if text else None
    except (metadata.PackageNotFoundError, ValueError):
        return None


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


@functools.cache
def run_environment() -> dict[str, Any]:
    """What a run records of where it runs (store.records.PROVENANCE_KEYS)."""
    commit, dirty = source_commit(Path(__file__).resolve().parents[1])  # the package folder, delibctl/
    if commit is None:  # not run from a checkout: the commit pip installed, if it installed one
        commit = installed_commit()
        dirty = False if commit is not None else None
    return {"commit": commit, "dirty": dirty, "python": platform.python_version(),
            **{key: _version(dist) for key, dist in _LIBRARIES.items()}, "host": socket.gethostname()}
