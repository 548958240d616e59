"""What every command shares: the usage error, the config options, the subject options, output
paths made before any work, gain pairs and population names checked before any work."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path

from wristsim.config import Config, load_config, parse_set_options
from wristsim.errors import InputError

__all__ = ["UsageError", "add_command", "add_common_options", "add_subject_options",
           "check_population", "config_from_args", "gain_pairs", "json_number", "prepare_out_dir",
           "prepare_out_file", "seed_int"]


class UsageError(InputError):
    """Bad command-line input (reported as ``error: ...``, exit status 2)."""


def config_from_args(args: argparse.Namespace) -> Config:
    """The config of ``--config FILE`` and ``--set KEY=VALUE`` options."""
    return load_config(args.config, parse_set_options(args.set))


def _make_dir(p: Path) -> str | None:
    """Create folder ``p`` with its parents; the reason it cannot be, or None."""
    for part in (p, *p.parents):
        if part.exists() and not part.is_dir():
            return f"{part} exists and is not a folder"
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"cannot create the folder {p} ({exc.strerror})"
    if not os.access(p, os.W_OK | os.X_OK):
        return f"the folder {p} is not writable"
    return None


def prepare_out_dir(path: str | Path, flag: str = "--out") -> Path:
    """Create an output folder (parents included) before any work, or refuse it.

    Refuses only a path that is (or lies under) an existing file, or that cannot be created
    or written to.
    """
    p = Path(path)
    if (problem := _make_dir(p)) is not None:
        raise UsageError(f"{flag} {path}: {problem}")
    return p


def prepare_out_file(path: str | Path | None, suffixes: Sequence[str],
                     flag: str = "--out") -> Path | None:
    """Check an output file's suffix and create its folder before any work (None: no file)."""
    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise UsageError(f"{flag} {path}: expected a file ending in {' or '.join(suffixes)}")
    if p.is_dir():
        raise UsageError(f"{flag} {path}: is a folder, expected a file")
    if (problem := _make_dir(p.parent)) is not None:
        raise UsageError(f"{flag} {path}: {problem}")
    if p.exists() and not os.access(p, os.W_OK):
        raise UsageError(f"{flag} {path}: the file is not writable")
    return p


def gain_pairs(gains: list[list[str]] | None) -> list[tuple[float, float]]:
    if not gains:
        raise UsageError("give at least one --gains B K pair (B in Nms/rad, K in Nm/rad)")
    out = []
    for b_text, k_text in gains:
        try:
            B, K = float(b_text), float(k_text)
        except ValueError:
            raise UsageError(f"--gains {b_text} {k_text}: B and K must be numbers") from None
        if not (math.isfinite(B) and math.isfinite(K) and B > 0 and K > 0):
            raise UsageError(f"--gains {b_text} {k_text}: B [Nms/rad] and K [Nm/rad] must be "
                             "finite and > 0")
        out.append((B, K))
    return out


def json_number(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def check_population(name: str) -> str:
    """A known population's name, or the path of a population file (e.g. one written by
    ``wristsim calibrate``); anything else is a usage error naming the known ones."""
    from wristsim.sim.populations import known_populations, load_population
    from wristsim.sim.subjects import PopulationError

    if name in known_populations():
        return name
    if not (name.endswith(".toml") or "/" in name):
        raise UsageError(f"unknown population {name!r}; known: {', '.join(known_populations())}"
                         " (or give a population file, FILE.toml)")
    try:
        load_population(name)
    except PopulationError as exc:
        raise UsageError(str(exc)) from None
    return name


def add_common_options(p: argparse.ArgumentParser) -> None:
    """``--config FILE`` and repeated ``--set KEY=VALUE``."""
    p.add_argument("--config", metavar="FILE", help="TOML file overriding the defaults")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override one config key, e.g. control.kp=0.02 (repeatable)")




def seed_int(text: str) -> int:
    """An argparse ``type`` for seeds: an integer >= 0 (numpy's generators refuse negatives)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} is negative; a seed is an integer >= 0")
    return value


def add_subject_options(p: argparse.ArgumentParser, *, seed_default: int | None = None,
                        seed_help: str = "optimizer and noise seed (optim.seed)") -> None:
    """``--population``, ``--subject-seed`` and ``--seed``: which subject, which noise."""
    p.add_argument("--population", default="healthy",
                   help="population name (models/populations) or a population file")
    p.add_argument("--subject-seed", type=seed_int, default=1, help="seed of the subject draw")
    p.add_argument("--seed", type=seed_int, default=seed_default, help=seed_help)


def add_command(sub: argparse._SubParsersAction, handlers: dict, name: str,
                handler: Callable[[argparse.Namespace], int], help: str, *,
                common: bool = True) -> argparse.ArgumentParser:
    """Add the subcommand ``name`` run by ``handler``; with ``common``, its ``--config`` and
    ``--set`` options. Returns its parser for the command's own options."""
    p = sub.add_parser(name, help=help)
    if common:
        add_common_options(p)
    handlers[name] = handler
    return p
