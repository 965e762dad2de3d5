"""What help shows: the registry's names in an option's help, and the word a user types after it."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import typer
import typer.core

# Help texts name the registered processes, selectors and learners, plugins included. Finding the plugins
# reads every installed package's entry points (importlib.metadata: about a third of what
# `delibctl --help` costs beyond typer), so an option's help holds one of these markers and the
# root group writes the names in only for the command being run or asked for help
# (OneLineErrors.resolve_command); `delibctl --help` and `--version` never look for plugins.
PROCESS_CHOICES = "{registry_processes}"
SELECTOR_CHOICES = "{registry_selectors}"
LEARNER_CHOICES = "{registry_learners}"
KIND_CHOICES = "{registry_kinds}"  # study kinds (registry.STUDY_KINDS)


def _registry_names() -> dict[str, Callable[[], tuple[str, ...]]]:
    from delibctl.registry import LEARNERS, STUDY_KINDS, process_names, selector_names

    return {PROCESS_CHOICES: process_names, SELECTOR_CHOICES: selector_names, LEARNER_CHOICES: LEARNERS.names,
            KIND_CHOICES: STUDY_KINDS.names}


def expand_choices(command: Any) -> None:
    """Write the registry's names into the help of ``command``'s options (and its subcommands')."""
    from delibctl.registry import choices_help

    names = _registry_names()
    stack = [command]
    while stack:
        cmd = stack.pop()
        stack.extend(getattr(cmd, "commands", {}).values())
        for param in cmd.params:
            text = getattr(param, "help", None)
            if text and "{registry_" in text:
                for marker, listed in names.items():
                    if marker in text:
                        text = text.replace(marker, choices_help(listed))
                param.help = text


class PlainArgument(typer.core.TyperArgument):
    """An argument shown as ``NAME`` in usage and help, not typer's ``{name}`` and ``<str>``."""

    def display_type(self, ctx: Any) -> str:
        return ""

    def _usage_display_name(self) -> str:
        name = self.display_name_raw if self.required else f"[{self.display_name_raw}]"
        return name + ("..." if self.nargs != 1 else "")


# What help shows after an option: the word a user types there (`--trials N`), not typer's
# `<int>`. By option name first, then by the option's type; an explicit metavar= wins.
METAVARS = {
    "--name": "NAME", "--profiles": "NAME", "--study": "NAME", "--resume": "NAME",
    "--process": "PROCESS", "--selector": "SELECTOR", "--rule": "RULE", "--format": "FORMAT",
    "--variant": "KEY", "--param": "SECTION.KEY=V1,V2", "--feature": "FEATURE=VALUE", "--class": "CLASS",
    "--budget": "MS", "--deadline-ms": "MS", "--quality": "METRES", "--tolerance": "METRES", "--alpha": "RATE",
    "--kind": "KIND", "--status": "STATUS", "--limit": "N",
}
TYPE_METAVARS = {"int": "N", "float": "X", "Path": "PATH", "str": "TEXT"}
JSON_HELP = "Print machine-readable JSON instead of tables."


def name_metavar(param: Any) -> None:
    """Give an option without its own metavar the one METAVARS (or its type) says, an argument
    its name in capitals, a --json flag without help the common one."""
    kind = getattr(param, "param_type_name", "")
    if kind == "argument":
        if param.metavar is None:
            param.metavar = param.name.upper()
        if isinstance(param, typer.core.TyperArgument):
            param.__class__ = PlainArgument
        return
    if kind != "option":
        return
    if "--json" in param.opts and not param.help:
        param.help = JSON_HELP
    if param.metavar is not None or getattr(param, "is_flag", False):
        return
    named = next((METAVARS[o] for o in param.opts if o in METAVARS), None)
    if named is None:
        annotation = getattr(getattr(param, "type_descriptor", None), "annotation", None)
        text = getattr(annotation, "__name__", None) or str(annotation)
        named = next((v for k, v in TYPE_METAVARS.items() if k in text), None)
    if named is not None:
        param.metavar = named
