"""``python -m world``: the simulator and referee of a run (see :mod:`world.cli`)."""

import sys

from world.cli import main

sys.exit(main())
