"""Start-up: asking for help loads none of the heavy libraries, whatever command it is asked of.

Every command pays its imports before it does anything, and help is what a user types first
(docs/performance.md: `delibctl --help` within 2x `import typer`, no heavy module loaded). A
module-level import of the store from one CLI module (2de3392) made every command's start load
SQLAlchemy, numpy and pymunk: 1.2 s instead of 0.3 s. The benchmark measured it, but nothing
failed. These checks do, in a fresh interpreter each (an import cannot be undone in this one).
"""

from __future__ import annotations

import json
import subprocess
import sys

from support import command_paths

HEAVY = ("numpy", "pymunk", "sqlalchemy", "alembic", "matplotlib", "scipy", "sklearn", "rich", "dask")

# In a fresh interpreter: each command line's help through the CLI's own entry point, then the
# heavy modules (and the plugin scan's importlib.metadata) that are loaded.
PROBE = r"""
import json, sys
from delibctl.cli.app import main
lines, modules = json.loads(sys.argv[1]), json.loads(sys.argv[2])
for args in lines:
    sys.argv = ["delibctl", *args]
    try:
        main()
    except SystemExit:
        pass
print(json.dumps(sorted(m for m in modules if m in sys.modules)))
"""


def loaded_after(command_lines: list[list[str]], modules: tuple[str, ...]) -> list[str]:
    out = subprocess.run([sys.executable, "-c", PROBE, json.dumps(command_lines), json.dumps(list(modules))],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_help_and_version_load_no_heavy_module_and_look_for_no_plugin() -> None:
    assert loaded_after([["--help"]], (*HEAVY, "importlib.metadata")) == []
    assert loaded_after([["--version"]], (*HEAVY, "importlib.metadata")) == []


def test_no_commands_help_loads_a_heavy_module() -> None:
    commands = command_paths(leaves_only=False)  # the groups' help too
    assert len(commands) > 40 and ("train",) in commands and ("profiles", "show") in commands
    # (the plugin scan is allowed here: a command's help names the installed plugins)
    assert loaded_after([[*words, "--help"] for words in commands], HEAVY) == []
