"""``python -m tolsynth`` = the ``tolsynth`` console script."""

import sys

from .cli import main

sys.exit(main())
