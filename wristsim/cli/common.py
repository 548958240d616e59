"""What every command shares: the usage error, the config options, the subject options, the
argparse types of seeds and finite numbers, output paths checked before any work and made
before any write, gain pairs and population names checked before any work.

The order of a command: check every argument (options, input files and folders, output paths
without creating them), then create the output folders, then work and write."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path

from wristsim.config import Config, load_config, parse_set_options
from wristsim.errors import InputError

__all__ = ["GAIN_RANGE", "UsageError", "add_command", "add_common_options",
           "add_subject_options", "check_out_dir", "check_out_file", "check_population",
           "config_from_args", "finite_float", "gain_pairs", "json_number", "population_help",
           "prepare_out_dir", "prepare_out_file", "seed_int"]

#: The admittance gains a command accepts, for ``B_y`` [Nms/rad] and ``K_y`` [Nm/rad] alike:
#: the config's gain box (``optim.B_max`` etc., at most 1e6) and six decades below 1. Far
#: beyond any wrist (about 1e-3 to 10), and wide enough that every criterion is computed
#: without overflow in float64 (``tests/test_cli_errors.py`` checks the verdicts there against
#: exact rational and 50-digit evaluations); gains outside it are refused, not computed.
GAIN_RANGE: tuple[float, float] = (1e-6, 1e6)


class UsageError(InputError):
    """Bad command-line input (reported as ``error: ...``, exit status 2)."""


def config_from_args(args: argparse.Namespace) -> Config:
    """The config of ``--config FILE`` and ``--set KEY=VALUE`` options; with
    ``--population-task``, the task targets the ``--population`` file was calibrated with
    (:func:`wristsim.riglogs.calibrate.calibrated_task`) under the ``--set`` ones."""
    overrides = parse_set_options(args.set)
    if getattr(args, "population_task", False):
        overrides = {**population_task(check_population(args.population)), **overrides}
    return load_config(args.config, overrides)


def population_task(population: str) -> dict[str, float]:
    """The ``task.*`` overrides [rad] a population file written by ``wristsim calibrate``
    records (they replace a ``--config`` file's too); a usage error for a population that
    records none."""
    from wristsim.riglogs.calibrate import calibrated_task
    from wristsim.sim.populations import population_path

    task = calibrated_task(population_path(population))
    if not task:
        raise UsageError(f"--population-task: {population} records no task targets (only a "
                         "population written by `wristsim calibrate` does)")
    return task


def add_population_task_option(p: argparse.ArgumentParser) -> None:
    """``--population-task``: the task targets the population was calibrated with."""
    p.add_argument("--population-task", action="store_true",
                   help="set the task targets (task.target_*) to those the --population file "
                        "was calibrated with (its '# task.' lines); --set still wins")


def _dir_problem(p: Path) -> str | None:
    """Why folder ``p`` cannot be (or be made) a writable folder, or None; creates nothing."""
    for part in (p, *p.parents):
        if part.exists():
            if not part.is_dir():
                return f"{part} exists and is not a folder"
            if not os.access(part, os.W_OK | os.X_OK):
                return (f"the folder {p} is not writable" if part == p
                        else f"cannot create the folder {p} ({part} is not writable)")
            return None
    return None


def _make_dir(p: Path) -> str | None:
    """Create folder ``p`` with its parents; the reason it cannot be, or None."""
    if (problem := _dir_problem(p)) is not None:
        return problem
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"cannot create the folder {p} ({exc.strerror})"
    if not os.access(p, os.W_OK | os.X_OK):
        return f"the folder {p} is not writable"
    return None


def check_out_dir(path: str | Path, flag: str = "--out") -> Path:
    """An output folder that :func:`prepare_out_dir` can make, checked without creating it."""
    p = Path(path)
    if (problem := _dir_problem(p)) is not None:
        raise UsageError(f"{flag} {path}: {problem}")
    return p


def prepare_out_dir(path: str | Path, flag: str = "--out") -> Path:
    """Create an output folder (parents included) before any work, or refuse it.

    Refuses only a path that is (or lies under) an existing file, or that cannot be created
    or written to. A command checks its inputs first (:func:`check_out_dir` checks this
    folder without creating it).
    """
    p = Path(path)
    if (problem := _make_dir(p)) is not None:
        raise UsageError(f"{flag} {path}: {problem}")
    return p


def _file_problem(p: Path, suffixes: Sequence[str]) -> str | None:
    """Why ``p`` cannot be an output file ending in one of ``suffixes``, or None."""
    if p.suffix.lower() not in suffixes:
        return f"expected a file ending in {' or '.join(suffixes)}"
    if p.is_dir():
        return "is a folder, expected a file"
    if p.exists() and not os.access(p, os.W_OK):
        return "the file is not writable"
    return _dir_problem(p.parent)


def check_out_file(path: str | Path | None, suffixes: Sequence[str],
                   flag: str = "--out") -> Path | None:
    """An output file that :func:`prepare_out_file` accepts, checked without creating its
    folder (None: no file)."""
    if path is None:
        return None
    p = Path(path)
    if (problem := _file_problem(p, suffixes)) is not None:
        raise UsageError(f"{flag} {path}: {problem}")
    return p


def prepare_out_file(path: str | Path | None, suffixes: Sequence[str],
                     flag: str = "--out") -> Path | None:
    """Check an output file's suffix and create its folder before any work (None: no file)."""
    p = check_out_file(path, suffixes, flag)
    if p is not None and (problem := _make_dir(p.parent)) is not None:
        raise UsageError(f"{flag} {path}: {problem}")
    return p


def gain_pairs(gains: list[list[str]] | None) -> list[tuple[float, float]]:
    """The ``--gains B K`` pairs as numbers, each within :data:`GAIN_RANGE`.

    Parameters
    ----------
    gains : list of [str, str] or None
        The texts of the ``--gains`` options (``action="append"``, ``nargs=2``).

    Returns
    -------
    list of (float, float)
        ``(B_y [Nms/rad], K_y [Nm/rad])`` pairs.

    Raises
    ------
    UsageError
        No pair, a text that is not a number, or a gain that is not finite or outside
        :data:`GAIN_RANGE`.
    """
    if not gains:
        raise UsageError("give at least one --gains B K pair (B in Nms/rad, K in Nm/rad)")
    lo, hi = GAIN_RANGE
    out = []
    for b_text, k_text in gains:
        try:
            B, K = float(b_text), float(k_text)
        except ValueError:
            raise UsageError(f"--gains {b_text} {k_text}: B and K must be numbers") from None
        if not (math.isfinite(B) and math.isfinite(K) and B > 0 and K > 0):
            raise UsageError(f"--gains {b_text} {k_text}: B [Nms/rad] and K [Nm/rad] must be "
                             "finite and > 0")
        if not (lo <= B <= hi and lo <= K <= hi):
            raise UsageError(f"--gains {b_text} {k_text}: B [Nms/rad] and K [Nm/rad] must lie "
                             f"in [{lo:g}, {hi:g}]")
        out.append((B, K))
    return out


def finite_float(text: str) -> float:
    """An argparse ``type`` for a real number: finite (not nan, inf or -inf)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def json_number(x: float) -> float | None:
    """``x`` as a JSON number, or None (``null``) if it is not finite."""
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


def population_help(what: str = "subject population") -> str:
    """The help line of a ``--population`` option: the shipped names, or a file."""
    from wristsim.sim.populations import known_populations

    return (f"{what}: one of {', '.join(known_populations())} (shipped in models/populations) "
            "or a population file FILE.toml, e.g. written by calibrate")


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
                   help=population_help("population of the subjects (default healthy)"))
    p.add_argument("--subject-seed", type=seed_int, default=1,
                   help="seed of the subject draw (integer >= 0)")
    p.add_argument("--seed", type=seed_int, default=seed_default,
                   help=f"{seed_help} (integer >= 0)")
    add_population_task_option(p)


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
