"""Scripted faults of a distributed run (declared in :mod:`runtime.faults`, which the launcher
shares): re-exported for the world process."""

from runtime.faults import HOLDER, SIGNALS, FaultSpec, scenario_faults

__all__ = ["HOLDER", "SIGNALS", "FaultSpec", "scenario_faults"]
