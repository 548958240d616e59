"""The project's model data: MJCF models, default parameters and subject populations.

Installed as the package data ``wristsim.models`` (``importlib.resources.files``); the folder
is ``models/`` at the repository root (``pyproject.toml`` maps it). No code lives here.
"""
