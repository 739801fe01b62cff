"""Valve amplifier in Python, packed by pythonfmu3 as an FMI 3.0 Co-Simulation FMU.

Exercises a Python-in-FMU slave (slow steps), a direct feedthrough output, a discrete
counter and a time event met at a communication point:

- ``current`` [A] = ``gain`` [A/%] * ``command`` [%] while enabled, computed when read
  (direct feedthrough: it follows the input set before the step);
- ``steps``: the number of ``do_step`` calls (a discrete state);
- ``enabled``: true until the watchdog trips at the first communication point at or after
  ``watchdog_time`` [s]; from then ``current`` is 0 (fail-safe).
"""
from pythonfmu3 import Boolean, Float64, Fmi3Causality, Fmi3Slave, Fmi3Variability, Int32
from pythonfmu3.unit import Unit


class ValveAmplifier(Fmi3Slave):
    author = "hydrahil tests"
    description = "Valve amplifier: command in %, coil current out, watchdog"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.command = 0.0
        self.gain = 0.004
        self.watchdog_time = 0.5
        self.steps = 0
        self.enabled = True
        self.register_units([Unit("%", factor=0.01), Unit("A", A=1), Unit("A/%", A=1, factor=100.0), Unit("s", s=1)])
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("command", causality=Fmi3Causality.input, start=0.0,
                                       variability=Fmi3Variability.continuous, unit="%"))
        self.register_variable(Float64("gain", causality=Fmi3Causality.parameter, start=0.004,
                                       variability=Fmi3Variability.tunable, unit="A/%"))
        self.register_variable(Float64("watchdog_time", causality=Fmi3Causality.parameter, start=0.5,
                                       variability=Fmi3Variability.fixed, unit="s"))
        self.register_variable(Float64("current", causality=Fmi3Causality.output,
                                       variability=Fmi3Variability.continuous, unit="A",
                                       getter=self.coil_current))
        self.register_variable(Int32("steps", causality=Fmi3Causality.output, variability=Fmi3Variability.discrete))
        self.register_variable(Boolean("enabled", causality=Fmi3Causality.output,
                                       variability=Fmi3Variability.discrete))

    def coil_current(self) -> float:
        """The coil current [A] of the present command, 0 once the watchdog tripped."""
        return self.gain * self.command if self.enabled else 0.0

    def do_step(self, current_time, step_size):
        self.time = current_time + step_size
        self.steps += 1
        if self.time >= self.watchdog_time - 1e-12:
            self.enabled = False
        return True
