"""Whether a process id names a live process (for the launcher's children, a run's leftovers)."""

from __future__ import annotations

import os


def pid_alive(pid: int) -> bool:
    """``pid`` is a live process (one we may not signal counts: it exists)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
