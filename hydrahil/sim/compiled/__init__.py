"""The lockstep run as one compiled loop: the same frames, bits and numbers, machine code.

:func:`hydrahil.lockstep_run.run_lockstep` with ``compiled=False`` runs nodes, codec, E2E
and the modelled link as Python objects, one ``can.Message`` per frame: about 50 us per
simulated ms. For the runs sweeps, studies and gain searches make most - the chapter-1
valve cylinder with its default law (:class:`~hydrahil.controllers.robust_pi.RobustPI`)
or the book's printed one (:class:`~hydrahil.controllers.robust_pi.RobustPIPrinted`),
the chapter-2 EHA with its :class:`~hydrahil.controllers.flatness.FlatnessLaw` and the
chapter-4 pump cylinder with its
:class:`~hydrahil.controllers.ndc.NeuralDisturbanceObserverControl`, on the drive's native
matrix, a step or multistep reference, no injected faults; and an FMU (FMI 2.0 or 3.0,
co-simulation, or model exchange on the RK4 substeps) in the valve cylinder's place under
its robust-pi law, bound onto that drive's own matrix signal by signal -
:func:`~hydrahil.sim.compiled.run.run_compiled` (which :func:`run_lockstep` dispatches to)
does the same run in one numba call: the plant node's tick (integrate, sample, quantise,
protect, send, take the newest valid command, watchdog, status frame), the controller
node's (E2E check, decode, law on each complete sensor set or on its cycle, staleness,
zero commands, status frame) and the link's discrete-event schedule (frame bits with the
stuff bits the payload causes, arbitration by ID, transmit queues of bounded depth,
latency, jitter, drops and single-bit corruptions from the same seeded draws).

Its modules mirror the originals they run:

* :mod:`.e2e` - the E2E check of :mod:`hydrahil.matrix.e2e` (its ``counter_check``);
* :mod:`.codec` - pack and unpack of :mod:`hydrahil.matrix.codec` over field tables;
* :mod:`.link` - :class:`~hydrahil.bus.link.CanLink`'s schedule (its ``data_frame_bits``);
* :mod:`.laws` - the reference and the law steps of :mod:`hydrahil.controllers.robust_pi`,
  :mod:`hydrahil.controllers.flatness` and :mod:`hydrahil.controllers.ndc`, one law kind each;
* :mod:`.loop` - the lockstep loop of :mod:`hydrahil.runtime.lockstep` with both nodes' ticks,
  one plant kind per drive, each with its parameters in a record of its own
  (:class:`~hydrahil.sim.compiled.loop.PlantStart`: the pump cylinder's 26 values apart from
  the 17 of the valve cylinder and the EHA, read by its module's index constants);
* :mod:`.ccall` - C functions called by their address from machine code;
* :mod:`.fmu_plant` - the FMU plant's ``SetReal``/``DoStep``/``GetReal`` (FMI 3.0: ``Float64``)
  called through the addresses of the functions FMPy loaded, as
  :class:`~hydrahil.plants.fmu.exchange.TickExchange` calls them from Python;
* :mod:`.fmu_rk4` - a model-exchange FMU's RK4 substeps and events, as
  :class:`~hydrahil.plants.fmu.solvers.Rk4Stepper` takes them;
* :mod:`.plan` - the tables of a spec, built once per configuration;
* :mod:`.run` - a run and its result records (:class:`~hydrahil.lockstep_run.LockstepRun`'s fields).

The frame-bit arithmetic, the E2E counter state machine, the law steps (the flatness
law's reference fit and prediction; the NDC law's surface, virtual force and input, its
two disturbance observers and its constrained error), the plants' held intervals, the
EHA's and the pump cylinder's sensor readings and the pump's held speed command are the
node engine's own ``jitable`` functions, called here as machine code; the codec, the
unrolled CRC and the arbitration comparison are kept as twins (a shared kernel would slow
the node engine per frame; each twin's home module says so). What strings the law's
pieces together per step (:func:`~hydrahil.sim.compiled.laws.flatness_step`,
:func:`~hydrahil.sim.compiled.laws.ndc_step`) follows its law's ``step`` line by line.
``tests/sim/test_compiled_lockstep.py`` compares the two engines bit for bit on the grid, on
overloaded slow links, with drops, corruption and jitter, and on the controller's own
cycle; ``tests/sim/test_compiled_fmu.py`` does so with C FMUs (FMI 2.0 and 3.0, co-simulation and
model exchange) and hydrahil's exported Python ones, also where the FMU fails (the plant node in FAULT on both). Whatever the compiled loop does not model (another drive, law, matrix or
reference, a reference prefilter, an NDC law with other derivatives, faults, a topology,
a diverging plant, a model-exchange FMU on CVode, an FMU on another matrix, numba missing or
``HYDRAHIL_JIT=0``) runs on the node engine, which stays the reference:
:func:`~hydrahil.sim.compiled.plan.compiled_plan` says why a spec does not qualify.
"""
