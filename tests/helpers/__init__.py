"""What the tests share: the harness of real runs (:mod:`tests.helpers.runs`), the hostile peer
(:mod:`tests.helpers.hostile`), the ring peer process (``ring_peer.py``) and the repository's
root."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
