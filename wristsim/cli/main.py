"""Command-line interface: ``wristsim <command>`` (also ``python -m wristsim``).

Every command accepts ``--config FILE`` and repeated ``--set KEY=VALUE`` (dotted config
keys, e.g. ``--set control.kp=0.02``). Bad input prints one ``error:`` line to stderr and
exits with status 2 before anything is written.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Callable, Sequence
from importlib.metadata import entry_points, version
from typing import NoReturn

from wristsim.errors import InputError

__all__ = ["PLUGIN_GROUP", "main"]

#: Entry-point group through which every command group registers, wristsim's own included
#: (so that this module imports no command's package): each entry is
#: ``register(subparsers, handlers)``.
PLUGIN_GROUP = "wristsim.commands"

#: The order of the known groups on the help page; groups of other packages follow by name.
GROUP_ORDER = ("sim", "logs", "hardware", "optim", "scale")


class Parser(argparse.ArgumentParser):
    """argparse, with bad options reported as the project reports every bad input: one
    ``error:`` line on stderr (no usage block; ``--help`` shows it) and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


DESCRIPTION = """\
wristsim: a MuJoCo testbed for tuning the admittance controller of a 1-DOF wrist
rehabilitation robot with NSGA-II bounded by passivity, and for running the same
optimizer on the real rig over CAN.

Every command accepts --config FILE and repeated --set KEY=VALUE. Bad input prints one
"error:" line and exits with status 2 before anything is written. The README (README.md in
the source tree) and its docs/ pages say how to use each command."""


def _parser() -> tuple[argparse.ArgumentParser, dict[str, Callable[[argparse.Namespace], int]]]:
    parser = Parser(prog="wristsim", description=DESCRIPTION,
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    # the installed distribution's version: wristsim.__version__, read by the build (this
    # module imports no package of a command, wristsim's own included: tests/test_layout.py)
    parser.add_argument("--version", action="version", version=f"wristsim {version('wristsim')}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                help="one of the commands below; wristsim COMMAND --help "
                                     "shows its options")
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
        status = handlers[args.command](args)
        sys.stdout.flush()       # a closed pipe shows here, not in the interpreter's exit
        return status
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # what was durable stays durable (the ledger commits every evaluation)
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (``wristsim logs summary DIR | head``): stop quietly, as Unix
        # tools do; point stdout at /dev/null so that the interpreter's final flush is silent
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
