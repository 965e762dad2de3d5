"""The command line. Importing this package first sets typer's help style (see below)."""

import os

# Plain (click-style) help unless TYPER_USE_RICH=1: typer's rich help imports rich's markdown
# and traceback machinery (markdown-it, pygments), which alone doubles `delibctl --help`'s
# start-up (docs/performance.md). typer reads the variable when it is first imported, and
# every entry point (the console script, python -m delibctl) imports this package before it.
os.environ.setdefault("TYPER_USE_RICH", "0")
