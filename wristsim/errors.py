"""The one base class of errors in what a user gave (a file, an option, a folder).

Every command reports an :class:`InputError` as one ``error: ...`` line and exit status 2
(:func:`wristsim.cli.main.main`); each module raises its own subclass (``ConfigError``,
``LogFormatError``, ``LedgerError``, ...), so that a command needs no error wrapping of its own.
"""

from __future__ import annotations

__all__ = ["InputError"]


class InputError(ValueError):
    """Bad input from the user: reported as ``error: <message>``, exit status 2."""
