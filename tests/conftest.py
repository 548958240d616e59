"""Shared test paths. ``FIRST_READING`` is the first-reading soft rig (the shipped defaults
before they became the identified rig, issue 16): the tests whose physics needs it (passive
gains under ``sampled``, analytic tolerances derived for it) load it explicitly."""

from __future__ import annotations

from pathlib import Path

FIRST_READING = Path(__file__).resolve().parents[1] / "models" / "params" / "presets" / \
    "first-reading.toml"
