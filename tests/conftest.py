"""Shared test paths (the shipped defaults are the identified rig).

``FIRST_READING`` is the first-reading soft rig (the shipped defaults before they became the
identified rig): the tests whose physics needs it (passive gains under ``sampled``, analytic
tolerances derived for it) load it explicitly. ``HEALTHY_FIRST_READING`` is the first-reading
healthy population (no movement-to-movement scatter, 0.22 s reactions, 0.5 s movements), for
the tests whose numbers on subjects were derived on it.
"""

from __future__ import annotations

from pathlib import Path

_ROOT = Path(__file__).resolve().parents[1]
FIRST_READING = _ROOT / "models" / "params" / "presets" / "first-reading.toml"
GAME_TASK = _ROOT / "models" / "params" / "presets" / "game-task.toml"
HEALTHY_FIRST_READING = _ROOT / "tests" / "data" / "healthy-first-reading.toml"
