"""Run outputs shared by ``ringfence sim`` and ``ringfence run``: summary JSON and metrics CSV.

The writers live in :mod:`world.output` (the world process writes them too); re-exported here.
"""

from world.output import METRICS_HEADER, read_metrics, write_metrics, write_summary

__all__ = ["METRICS_HEADER", "read_metrics", "write_metrics", "write_summary"]
