"""The ``wristsim`` command line: :mod:`wristsim.cli.main` (the parser, built from the
``wristsim.commands`` entry points), :mod:`wristsim.cli.common` (shared options and errors)."""
