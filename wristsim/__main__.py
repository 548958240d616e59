"""``python -m wristsim``: the same as the ``wristsim`` console script."""

import sys

from wristsim.cli.main import main

sys.exit(main())
