"""The ``polycheck`` console script.

Subcommands are plug-ins found through the ``polycheck.commands`` entry-point group: each entry point names
a :class:`Command` object. Only the chosen subcommand's module is imported, so ``polycheck`` never imports
the server or the model unless asked to (and ``polycheck --help`` imports neither).

A command module stays light at import time: heavy imports (fastapi, torch, matplotlib) go inside ``run``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points

ENTRY_POINT_GROUP = "polycheck.commands"


@dataclass(frozen=True)
class Command:
    """One subcommand: ``add_arguments(parser)`` declares its options, ``run(args)`` returns an exit code."""

    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    extra: str | None = None  # the pip extra it needs, named in the error when an import fails


def _commands() -> dict[str, EntryPoint]:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def _describe(entry: EntryPoint) -> str:
    """The command's one-line help (command modules are light at import), or why it cannot load."""
    try:
        command = entry.load()
    except ImportError as exc:
        return f"(unavailable: {exc.name or exc})"
    return str(getattr(command, "help", "")).split("\n")[0]


def _usage(commands: dict[str, EntryPoint]) -> str:
    width = max((len(name) for name in commands), default=0)
    names = "\n".join(f"  {name.ljust(width)}  {_describe(commands[name])}" for name in sorted(commands))
    return (
        "usage: polycheck <command> [options]\n\n"
        f"commands:\n{names}\n\n"
        "`polycheck <command> --help` describes one command."
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    from polycheck.runtime import quiet_idle_threads

    quiet_idle_threads()  # a program's choice, made here: before any command runs a parallel kernel
    args = list(sys.argv[1:] if argv is None else argv)
    commands = _commands()
    if not args or args[0] in ("-h", "--help"):
        print(_usage(commands))
        return 0 if args else 2
    if args[0] == "--version":
        from polycheck import __version__

        print(__version__)
        return 0
    name = args[0]
    if name not in commands:
        print(f"polycheck: unknown command {name!r}\n\n{_usage(commands)}", file=sys.stderr)
        return 2
    try:
        command = commands[name].load()
    except ImportError as exc:
        print(f"polycheck {name}: cannot load the command ({exc})", file=sys.stderr)
        return 1
    if not (callable(getattr(command, "run", None)) and callable(getattr(command, "add_arguments", None))):
        print(f"polycheck {name}: entry point does not name a polycheck.cli.Command", file=sys.stderr)
        return 1
    parser = argparse.ArgumentParser(prog=f"polycheck {name}", description=command.help)
    command.add_arguments(parser)
    namespace = parser.parse_args(args[1:])
    try:
        return int(command.run(namespace))
    except ImportError as exc:
        hint = f" (pip install 'polycheck[{command.extra}]')" if command.extra else ""
        print(f"polycheck {name}: a dependency is missing: {exc}{hint}", file=sys.stderr)
        return 1
