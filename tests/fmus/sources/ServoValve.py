"""Servo valve spool as a first-order lag in Python, packed by pythonfmu as an FMI 2.0
Co-Simulation FMU (pythonfmu writes no units: each description names its unit).

- ``spool`` [% of rated opening] follows the clipped ``command`` [%] with time constant
  ``tau`` [s], integrated exactly over each step for the command held in it:
  ``spool <- target + (spool - target) exp(-h / tau)``, ``target = clip(command, -100, 100)``;
- ``saturated``: the held command lay beyond +-100 % in the last step (a discrete output).
"""
import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class ServoValve(Fmi2Slave):
    author = "hydrahil tests"
    description = "Servo valve spool: first-order lag of the clipped command"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.command = 0.0
        self.tau = 0.005
        self.spool = 0.0
        self.saturated = False
        self.register_variable(Real("command", causality=Fmi2Causality.input, start=0.0,
                                    description="spool command [%]"))
        self.register_variable(Real("tau", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                                    start=0.005, description="time constant of the spool [s]"))
        # outputs with exact start values: pythonfmu writes no InitialUnknowns for calculated ones
        self.register_variable(Real("spool", causality=Fmi2Causality.output, initial=Fmi2Initial.exact, start=0.0,
                                    description="spool position [% of rated opening]"))
        self.register_variable(Boolean("saturated", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                       start=False, variability=Fmi2Variability.discrete,
                                       description="the command was beyond +-100 % in the last step"))

    def do_step(self, current_time, step_size):
        target = min(max(self.command, -100.0), 100.0)
        self.saturated = target != self.command
        self.spool = target + (self.spool - target) * math.exp(-step_size / self.tau)
        return True
