"""``python -m agent``: one robot process (see :mod:`agent.cli`)."""

import sys

from agent.cli import main

sys.exit(main())
