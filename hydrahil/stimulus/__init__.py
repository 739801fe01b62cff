"""Stimulus: plant inputs, parameters, references and faults scheduled over a run.

:mod:`~hydrahil.stimulus.shapes` are the time functions (step, ramp, table, recorded
signal), :mod:`~hydrahil.stimulus.recorded` reads recorded signals from CSV columns or
from a recording decoded with its DBC, :mod:`~hydrahil.stimulus.file` reads and checks
a stimulus file, and :mod:`~hydrahil.stimulus.stage` applies it to a plant node at its
tick boundaries (both clocks). :mod:`~hydrahil.stimulus.replay` sends a recording beside
the run with renewed E2E counters and CRCs; :mod:`~hydrahil.stimulus.control` is the
control socket of a running plant (``hydrahil ctl``).
"""
from hydrahil.stimulus.file import Stimulus, load_stimulus
from hydrahil.stimulus.stage import StimulusStage, stimulus_summary

__all__ = ["Stimulus", "StimulusStage", "load_stimulus", "stimulus_summary"]
