"""``python -m geoswarm.runtime.cli``: the same entry point as the ``geoswarm`` console script."""

import sys

from . import main

sys.exit(main())
