"""The machinery behind :mod:`wristsim.config`: fields with a unit and a range, and their checks.

A config section is a frozen dataclass whose fields are made by :func:`param`: each carries its
unit, allowed range ``[lo, hi]`` (or ``(lo, hi]``), description and, for a string, its
allowed values. :func:`check_value` checks one value against its field; :func:`read_toml`,
:func:`merge_sections` and :func:`apply_overrides` gather the raw values of the sections from
TOML files and dotted ``section.key`` overrides. Every complaint is a :class:`ConfigError` that
names the key, the value, where it came from and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import field
from pathlib import Path
from typing import Any

from wristsim.errors import InputError

__all__ = ["ConfigError", "apply_overrides", "check_value", "merge_sections", "param",
           "parse_set_options", "read_toml"]


class ConfigError(InputError):
    """A configuration key, type or value is not allowed."""


def param(unit: str, lo: float | None = None, hi: float | None = None, *, doc: str,
          choices: tuple[str, ...] | None = None, lo_open: bool = False) -> Any:
    """A dataclass field carrying its unit, allowed range and description."""
    return field(metadata={"unit": unit, "lo": lo, "hi": hi, "doc": doc,
                           "choices": choices, "lo_open": lo_open})


def _range_text(meta: Mapping[str, Any]) -> str:
    """A field's allowed range with its unit, ``(0, 100] Nm/rad``; a dimensionless field's
    (unit ``-``) without one, ``[16, 100000]``."""
    bracket = "(" if meta["lo_open"] else "["
    unit = "" if meta["unit"] in ("-", "") else f" {meta['unit']}"
    return f"{bracket}{meta['lo']:g}, {meta['hi']:g}]{unit}"


def check_value(section: str, f: dataclasses.Field, value: Any, source: str) -> Any:
    """``value`` of field ``f`` of ``section`` as the field's type, or :class:`ConfigError`.

    Numbers must be finite and within the field's range (``lo <= value <= hi``, or
    ``lo < value`` when ``lo_open``); integers may be given as integral floats; strings must
    be one of the field's choices, if it has any. ``source`` names where the value came from.
    """
    key = f"{section}.{f.name}"
    meta = f.metadata
    allowed = "" if meta["lo"] is None else f"; allowed range is {_range_text(meta)}"
    if f.type in (tuple, "tuple[float, float]"):
        return _check_interval(key, f, value, source)
    want = f.type if isinstance(f.type, type) else {"float": float, "int": int, "str": str,
                                                      "bool": bool}[f.type]
    if want is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key} = {value!r} ({source}): expected a number{allowed}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{key} = {value!r} ({source}): must be finite{allowed}")
    elif want is int:
        if isinstance(value, bool) or not (isinstance(value, int)
                                           or (isinstance(value, float) and value.is_integer())):
            raise ConfigError(f"{key} = {value!r} ({source}): expected an integer{allowed}")
        value = int(value)
    elif want is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r} ({source}): expected true or false")
    elif want is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {value!r} ({source}): expected a string")
        if meta["choices"] and value not in meta["choices"]:
            raise ConfigError(f"{key} = {value!r} ({source}): allowed values are "
                              + ", ".join(repr(c) for c in meta["choices"]))
    lo, hi = meta["lo"], meta["hi"]
    if lo is not None:
        lo_bad = value <= lo if meta["lo_open"] else value < lo
        if lo_bad or value > hi:
            raise ConfigError(f"{key} = {value!r} ({source}): allowed range is "
                              f"{_range_text(meta)}")
    return value


def _check_interval(key: str, f: dataclasses.Field, value: Any, source: str
                    ) -> tuple[float, float]:
    """An interval field, ``[lo, hi]``: two finite numbers in the field's range, ``lo <= hi``."""
    if (not isinstance(value, list | tuple) or len(value) != 2
            or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)):
        raise ConfigError(f"{key} = {value!r} ({source}): expected [min, max], two numbers; "
                          f"allowed range is {_range_text(f.metadata)}")
    lo, hi = (check_value(key.split(".")[0], _as_float_field(f, key), v, source) for v in value)
    if lo > hi:
        raise ConfigError(f"{key} = {value!r} ({source}): min must not exceed max")
    return (lo, hi)


def _as_float_field(f: dataclasses.Field, key: str) -> dataclasses.Field:
    """The interval field ``f`` as a float field of the same name, range and unit."""
    g = field(metadata=f.metadata)
    g.name, g.type = key.split(".", 1)[1], float
    return g


def merge_sections(base: dict[str, dict[str, Any]], extra: Mapping[str, Any], source: str,
                   sections: Mapping[str, type]) -> None:
    """Copy the keys of ``extra`` (``{section: {key: value}}``) into ``base``; every section
    and key must be one of ``sections`` (section name -> dataclass)."""
    for name, values in extra.items():
        if name not in sections:
            raise ConfigError(f"unknown section [{name}] ({source}); known: "
                              + ", ".join(sections))
        if not isinstance(values, Mapping):
            raise ConfigError(f"[{name}] ({source}) must be a table of keys")
        known = {f.name for f in dataclasses.fields(sections[name])}
        for key, value in values.items():
            if key not in known:
                raise ConfigError(f"unknown key {name}.{key} ({source}); known in [{name}]: "
                                  + ", ".join(sorted(known)))
            base.setdefault(name, {})[key] = value


def apply_overrides(raw: dict[str, dict[str, Any]], overrides: Mapping[str, Any],
                    sections: Mapping[str, type]) -> None:
    """Merge dotted-key ``overrides`` (``{"section.key": value}``) into ``raw``."""
    nested: dict[str, dict[str, Any]] = {}
    for dotted, value in overrides.items():
        section, _, key = dotted.partition(".")
        if not section or not key or "." in key:
            raise ConfigError(f"override key {dotted!r} must look like 'section.key'")
        nested.setdefault(section, {})[key] = value
    merge_sections(raw, nested, "overrides", sections)


def _not_text(data: bytes) -> str | None:
    """Why ``data`` is not a TOML file's text (TOML is UTF-8), or None if it decodes."""
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        return "it is UTF-16 text; save it as UTF-8"
    if data.startswith(b"\xef\xbb\xbf"):
        return "it starts with a byte-order mark; save it as UTF-8 without one"
    if b"\x00" in data:
        return "it holds NUL bytes (binary data, or UTF-16 text without a byte-order mark)"
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        return f"it is not UTF-8 text (byte {exc.start} is 0x{data[exc.start]:02x})"
    return None


def read_toml(path: Path, what: str = "config file",
              error: type[InputError] = ConfigError) -> dict[str, Any]:
    """The tables of a TOML file.

    Parameters
    ----------
    path : Path
    what : str
        What the file is, for the messages (``"config file"``, ``"population file"``).
    error : type of InputError
        The error raised (default :class:`ConfigError`).

    Raises
    ------
    InputError
        ``error``: the file does not exist, is a folder, cannot be read, is not UTF-8 text
        (binary, UTF-16) or is not valid TOML; the message names the file.
    """
    try:
        data = path.read_bytes()
    except (FileNotFoundError, NotADirectoryError):
        raise error(f"{what} {path} does not exist") from None
    except IsADirectoryError:
        raise error(f"{what} {path} is a folder, expected a TOML file") from None
    except OSError as exc:
        raise error(f"{what} {path} cannot be read ({exc.strerror or exc})") from None
    if (problem := _not_text(data)) is not None:
        raise error(f"{what} {path} is not a TOML file: {problem}")
    try:
        return tomllib.loads(data.decode("utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {path} is not valid TOML: {exc}") from None


def parse_set_options(items: list[str] | None) -> dict[str, Any]:
    """Parse CLI ``--set KEY=VALUE`` items; VALUE is read as a TOML value, else a string."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. control.kp=0.02")
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        out[key.strip()] = value
    return out
