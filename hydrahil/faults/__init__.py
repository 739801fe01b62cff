"""Fault injection: sensor, frame, plant and flood faults with a start and a duration,
and the safety reactions each must be followed by (``docs/safety.md``).

From the command line (``hydrahil demo --fault drop:1.0:0.05:sender=controller``), from
a scenario file (:func:`load_scenario`) or from :class:`hydrahil.testing.PlantUnderTest`.
"""
from hydrahil.faults.kinds import KINDS
from hydrahil.faults.reactions import ReactionMonitor
from hydrahil.faults.scenario import load_scenario
from hydrahil.faults.session import FaultSession
from hydrahil.faults.spec import FaultSpec, make_fault, parse_fault

__all__ = ["KINDS", "FaultSession", "FaultSpec", "ReactionMonitor", "load_scenario", "make_fault", "parse_fault"]
