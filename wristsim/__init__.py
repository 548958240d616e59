"""wristsim: a MuJoCo testbed for passivity-bounded tuning of a wrist robot's admittance.

The analytic side lives in :mod:`wristsim.passivity`; configuration in
:mod:`wristsim.config`. ``__version__`` is the package's one statement of its version: the
build reads it from here (``pyproject.toml``: ``dynamic = ["version"]``).
"""

from wristsim.config import Config, ConfigError, load_config

__all__ = ["Config", "ConfigError", "__version__", "load_config"]

__version__ = "0.1.0"
