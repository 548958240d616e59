"""Command-line interface: ``wristsim <command>`` (also ``python -m wristsim``).

Every command accepts ``--config FILE`` and repeated ``--set KEY=VALUE`` (dotted config
keys, e.g. ``--set control.kp=0.02``). Bad input prints one ``error:`` line to stderr and
exits with status 2 before anything is written.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from importlib.metadata import entry_points

from wristsim.errors import InputError

__all__ = ["PLUGIN_GROUP", "main"]

#: Entry-point group through which every command group registers, wristsim's own included
#: (so that this module imports no command's package): each entry is
#: ``register(subparsers, handlers)``.
PLUGIN_GROUP = "wristsim.commands"

#: The order of the known groups on the help page; groups of other packages follow by name.
GROUP_ORDER = ("sim", "logs", "hardware", "optim", "scale")


def _parser() -> tuple[argparse.ArgumentParser, dict[str, Callable[[argparse.Namespace], int]]]:
    parser = argparse.ArgumentParser(prog="wristsim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    handlers: dict[str, Callable[[argparse.Namespace], int]] = {}

    def rank(ep) -> tuple[int, str]:
        return (GROUP_ORDER.index(ep.name) if ep.name in GROUP_ORDER else len(GROUP_ORDER),
                ep.name)

    for ep in sorted(entry_points(group=PLUGIN_GROUP), key=rank):
        ep.load()(sub, handlers)
    return parser, handlers


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``wristsim`` console script; returns the exit status."""
    parser, handlers = _parser()
    args = parser.parse_args(argv)
    try:
        return handlers[args.command](args)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
