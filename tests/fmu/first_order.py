"""A first-order lag as a Python FMU (pythonfmu3, FMI 3.0 co-simulation): y' = (K u - y) / tau.

Integrated exactly over each communication step (the input held): y <- K u + (y - K u) exp(-h / tau).
Each step busy-waits ``busy`` seconds of wall time first (default 0): an FMU too slow for the period.
"""
import math
import time

from pythonfmu3 import Float64, Fmi3Causality, Fmi3Slave, Fmi3Variability


class FirstOrder(Fmi3Slave):

    author = "hydrahil tests"
    description = "First-order lag, exact over a held-input step"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.K = 0.002
        self.tau = 0.05
        self.busy = 0.0
        self.register_variable(Float64("u", causality=Fmi3Causality.input, variability=Fmi3Variability.continuous,
                                       start=0.0))
        self.register_variable(Float64("y", causality=Fmi3Causality.output, variability=Fmi3Variability.continuous,
                                       initial="exact", start=0.0))
        self.register_variable(Float64("K", causality=Fmi3Causality.parameter, variability=Fmi3Variability.tunable,
                                       start=0.002))
        self.register_variable(Float64("tau", causality=Fmi3Causality.parameter,
                                       variability=Fmi3Variability.tunable, start=0.05))
        self.register_variable(Float64("busy", causality=Fmi3Causality.parameter,
                                       variability=Fmi3Variability.tunable, start=0.0))

    def do_step(self, current_time, step_size):
        until = time.perf_counter() + self.busy
        while time.perf_counter() < until:
            pass
        target = self.K * self.u
        self.y = target + (self.y - target) * math.exp(-step_size / self.tau)
        return True
