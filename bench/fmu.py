"""What an FMU plant costs: hydrahil's overhead per 1 ms tick, and the lockstep speed over CAN.

``python -m bench.fmu [--ticks 5000] [--runs 5] [--duration 2]`` builds the C cylinder FMU
of ``tests/fmu/cylinder`` (FMI 2.0, compiled by FMPy's CMake build with gcc) and prints:

* the FMU's bare loop per 1 ms step: ``setReal`` of the command, ``doStep``, ``getReal`` of
  the four outputs, once through FMPy's methods and once straight through ctypes (the
  fewest calls an importer can make) [us];
* the same step through :class:`~hydrahil.plants.fmu.FmuPlant` as the plant engine drives
  it (``apply_command``, ``advance`` with its checks and step timing, ``sensors``) [us];
* hydrahil's overhead per tick: the plant's tick less the ctypes loop [us] (the medians of
  ``--runs`` runs), and the cost of one ``time.perf_counter()`` call, to judge the host;
* the lockstep real-time factor of the closed loop over CAN (robust-pi on the foreign
  axis DBC, modelled 1 Mbit/s link) with the FMU plant, and of the same loop with the
  native valve-cylinder plant on the node engine, for scale;
* the lockstep real-time factor of the FMU bound onto the valve cylinder's own matrix
  (``tests/sim/test_compiled_fmu.py``'s binding), on the node engine and in the compiled
  loop (:mod:`hydrahil.sim.compiled.fmu_plant`: ``SetReal``/``DoStep``/``GetReal`` from
  machine code), side by side with their ratio (medians of ``--runs`` runs; instantiating
  the FMU is part of each run), with the FMU's own 100 RK4 substeps per step (``h_max`` 10 us)
  and with 10 (``h_max`` 0.1 ms), and as model exchange on hydrahil's RK4 substeps (0.1 ms).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1] / "tests"


def build_cylinder(folder: Path) -> tuple[Path, Path]:
    """The C cylinder FMU and its binding onto the foreign axis DBC, built into ``folder``."""
    sys.path.insert(0, str(TESTS / "fmu"))
    from conftest import CYLINDER_BINDING, FOREIGN_DBC, HERE, build_source_fmu

    fmu = build_source_fmu(HERE / "cylinder", folder / "cylinder.fmu")
    binding = folder / "cylinder.toml"
    binding.write_text(CYLINDER_BINDING.format(dbc=FOREIGN_DBC, fmu=fmu, extra=""))
    return fmu, binding


def bare_loop_us(maker, ticks: int) -> float:
    """Per step [us]: the FMU's own calls only (set the command, doStep, get the outputs)."""
    plant = maker()
    fmu, variables = plant.instance.fmu, plant.variables
    command = [variables.commands[0].value_reference]
    outputs = [v.value_reference for v in variables.outputs]
    t, dt = 0.0, 1e-3
    started = time.perf_counter()
    for k in range(ticks):
        fmu.setReal(command, [0.2 if k % 200 < 100 else -0.2])
        fmu.doStep(t, dt)
        fmu.getReal(outputs)
        t += dt
    spent = time.perf_counter() - started
    plant.close()
    return spent / ticks * 1e6


def ctypes_loop_us(maker, ticks: int) -> float:
    """Per step [us]: the same three calls straight through ctypes (:class:`TickExchange`)."""
    plant = maker()
    exchange = plant.exchange
    t, dt = 0.0, 1e-3
    started = time.perf_counter()
    for k in range(ticks):
        exchange.set_commands([0.2 if k % 200 < 100 else -0.2])
        exchange.do_step(t, dt)
        exchange.outputs()
        t += dt
    spent = time.perf_counter() - started
    plant.close()
    return spent / ticks * 1e6


def clock_call_us(calls: int = 100_000) -> float:
    """One ``time.perf_counter()`` call [us]: about 0.05 us on an idle desktop."""
    clock = time.perf_counter
    started = clock()
    for _ in range(calls):
        clock()
    return (clock() - started) / calls * 1e6


def plant_loop_us(maker, ticks: int) -> float:
    """Per tick [us]: the same through the FMU plant as the plant engine drives it."""
    from hydrahil.metrics.streaming import DurationHistogram

    plant = maker(DurationHistogram())
    started = time.perf_counter()
    for k in range(ticks):
        plant.apply_command({"ValveCommand": 20.0 if k % 200 < 100 else -20.0})
        plant.advance(1e-3)
        plant.sensors()
    spent = time.perf_counter() - started
    plant.close()
    return spent / ticks * 1e6


def lockstep_factor(binding: Path | None, duration: float, compiled: bool = False, params: dict | None = None,
                    runs: int = 1) -> float:
    """Simulated over wall time of the closed loop over CAN (the median of ``runs`` runs), on the
    node engine or in the compiled loop (which must take it), the whole of ``run_lockstep`` timed."""
    from hydrahil.lockstep_run import run_lockstep
    from hydrahil.run_spec import LinkSpec, RunSpec
    from hydrahil.sim.compiled.plan import compiled_plan
    from hydrahil.sim.compiled.run import CompiledRun, prepare

    spec = RunSpec(binding=None if binding is None else str(binding), clock="virtual", duration_s=duration,
                   params=params or {}, link=LinkSpec(1_000_000))
    if compiled:
        if not prepare([spec]):  # numba loads the loop (or compiles it) before the timed runs
            raise SystemExit(f"error: the compiled loop does not take the FMU run: {compiled_plan(spec)}")
    factors = []
    for _ in range(runs):
        started = time.perf_counter()
        run = run_lockstep(spec, compiled=compiled)
        factors.append(duration / (time.perf_counter() - started))
        assert isinstance(run, CompiledRun) == compiled
    return statistics.median(factors)


def native_matrix_binding(fmu: Path, folder: Path, extra: str = "") -> Path:
    """The C cylinder FMU bound onto the valve cylinder's own matrix, written into ``folder``
    (``extra``: lines of its [fmu] table)."""
    for tests in ("sim", "fmus"):
        sys.path.insert(0, str(TESTS / tests))
    from test_compiled_fmu import CYLINDER_VARIABLES, DBC, NATIVE_BINDING

    binding = folder / f"cylinder-native{len(extra)}.toml"
    binding.write_text(NATIVE_BINDING.format(dbc=DBC, fmu=fmu, extra=extra, **CYLINDER_VARIABLES))
    return binding


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=5000, help="1 ms ticks per run (default: %(default)s)")
    parser.add_argument("--runs", type=int, default=5, help="runs; medians are printed (default: %(default)s)")
    parser.add_argument("--duration", type=float, default=2.0, help="lockstep run [s] (default: %(default)s)")
    args = parser.parse_args(argv)
    from hydrahil.drives import get_drive
    from hydrahil.matrix.binding import load_binding
    from hydrahil.plants.fmu import fmu_plant_maker

    with tempfile.TemporaryDirectory() as folder:
        fmu, binding = build_cylinder(Path(folder))
        table = load_binding(binding).fmu
        assert table is not None
        signals = ("PistonPosition", "PistonVelocity", "PressureA", "PressureB", "ValveCommand")
        maker = fmu_plant_maker(fmu, table, get_drive("valve-cylinder").contract, signals, {})
        bare, raw, ours = [], [], []
        for _ in range(args.runs):  # interleaved: a busy host slows all three alike
            bare.append(bare_loop_us(maker, args.ticks))
            raw.append(ctypes_loop_us(maker, args.ticks))
            ours.append(plant_loop_us(maker, args.ticks))
        overhead = [o - r for o, r in zip(ours, raw, strict=True)]
        clock = clock_call_us()
        fmu_factor = lockstep_factor(binding, args.duration)
        native_factor = lockstep_factor(None, args.duration)
        native_binding = native_matrix_binding(fmu, Path(folder))
        side_by_side = {f"h_max {h_max * 1e6:5g} us": [
            lockstep_factor(native_binding, args.duration, compiled, {"h_max": h_max}, args.runs)
            for compiled in (False, True)] for h_max in (1e-5, 1e-4)}
        exchange = native_matrix_binding(fmu, Path(folder), 'interface = "model-exchange"\n')
        side_by_side["model exchange"] = [lockstep_factor(exchange, args.duration, compiled, runs=args.runs)
                                          for compiled in (False, True)]
    print(f"C cylinder FMU (FMI 2.0 co-simulation, 100 RK4 substeps per doStep), {args.ticks} ticks x {args.runs} runs")
    print(f"  bare loop through FMPy (set, doStep, get)   {statistics.median(bare):8.2f} us per 1 ms step")
    print(f"  bare loop through ctypes (set, doStep, get) {statistics.median(raw):8.2f} us per 1 ms step")
    print(f"  FmuPlant tick (command, advance, sensors)   {statistics.median(ours):8.2f} us per 1 ms tick")
    print(f"  hydrahil's overhead per tick                {statistics.median(overhead):8.2f} us (median)")
    print(f"  one time.perf_counter() call on this host   {clock:8.3f} us")
    print(f"  lockstep closed loop over CAN, FMU plant    {fmu_factor:8.1f} x real time ({args.duration:g} s)")
    print(f"  the same with the native plant (nodes)      {native_factor:8.1f} x real time")
    print(f"lockstep closed loop over CAN, the FMU on the drive's own matrix ({args.duration:g} s, "
          f"median of {args.runs} runs)")
    for case, (nodes, compiled) in side_by_side.items():
        print(f"  {case:>14}: node engine {nodes:7.1f} x, compiled loop {compiled:7.1f} x real time "
              f"({compiled / nodes:5.1f} times faster)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
