"""``python -m tolsynth`` = the ``tolsynth`` console script."""

import sys

from tolsynth.app.cli import main

sys.exit(main())
