"""Shared pytest configuration for the wristsim tests."""

from __future__ import annotations


def pytest_configure(config):
    # ``slow`` is registered in pyproject.toml; ``known_bug`` labels tests that fail on
    # purpose because they expose a reported defect of the code under test (deselect with
    # ``-m "not known_bug"``). The assertion is never weakened: fix the code, drop the mark.
    config.addinivalue_line(
        "markers",
        "known_bug(reason): the test fails because of a reported defect in the code under test",
    )
