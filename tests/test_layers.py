"""The package's layers: imports go one way, from higher layers to lower ones.

The import graph is built statically (``ast``) from every module of ``hydrahil``.
Every import counts, wherever it stands: at the top, inside a function (a lazy
import is a dependency all the same, only a later one) or under ``TYPE_CHECKING``;
so do ``importlib.import_module("hydrahil....")`` calls and ``"hydrahil.x.y:Name"``
strings, which :mod:`hydrahil.drives` resolves with importlib.

A *unit* is a subpackage (``hydrahil.controllers``) or a top-level module
(``hydrahil.drives``). Units may not import each other in a cycle, modules may not
either, and every import of another unit must go to a lower layer of :data:`LAYERS`.
"""
from __future__ import annotations

import ast
import itertools
import re
from pathlib import Path

import hydrahil

PACKAGE = Path(hydrahil.__file__).resolve().parent
BENCH = PACKAGE.parent / "bench"

#: Units from the lowest layer up; a unit may import only units of lower layers.
LAYERS = (
    ("errors", "jit"),   # jit: numba where available, else the same functions as Python
    ("executors",),       # process and thread pools, dask.distributed clusters
    ("trace",),           # labelled traces: what nodes write and every report reads
    ("matrix",),          # the CAN matrix: codec, E2E, CRC, units, bindings, topologies (bus/ is the wire)
    ("bus", "plants"),
    ("metrics", "runtime"),
    ("tuning",),          # gain design and generic searches: plants and metrics only
    ("controllers",),     # laws; robust-pi takes its designed gains from tuning
    ("drives",),          # registry of plant, matrix and laws per model
    ("nodes",),
    ("faults", "fmu_export"),   # fmu_export: a drive's plant written as an FMU
    ("restbus",),         # rest-bus nodes: every DBC message nobody else sends, faults in their send path
    ("stimulus",),        # plant inputs, parameters, references and faults scheduled over a run
    ("monitor",),         # the live stream of running nodes and the terminal dashboard that reads it
    ("devices",),         # CANopen devices (CiA 408 valve, 406 encoder, 402 drive) and their master
    ("machine",),         # a whole machine on one J1939 bus: the emulated machine, devices around its hydraulics
    ("sim",),
    ("run_spec",),        # one run described once: builds nodes, link, bus, faults
    ("lockstep_run",),    # one lockstep run of a spec: the compiled loop or the nodes, faults attached
    ("gain_search", "study", "testing"),
    ("sweep",),           # many lockstep runs; each as a study point runs
    ("pytest_plugin",),
    ("commands",),
    ("cli",),
    ("__main__",),
)

_LOADED_BY_NAME = re.compile(r"^(hydrahil(?:\.\w+)+):\w+$")


def _module_name(path: Path, package: Path = PACKAGE) -> str:
    parts = list(path.relative_to(package.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules(package: Path = PACKAGE) -> dict[str, Path]:
    return {_module_name(p, package): p for p in sorted(package.rglob("*.py"))}


def _imported(tree: ast.AST, module: str, is_package: bool, modules, top: str = "hydrahil") -> set[str]:
    """Modules of package ``top`` that ``module`` imports, by full name."""
    package = module if is_package else module.rpartition(".")[0]
    found = set()

    def add(name: str) -> None:
        while name and name not in modules:   # an attribute of a module: the module
            name = name.rpartition(".")[0]
        if name:
            found.add(name)

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == top:
                    add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == top:
                for alias in node.names:
                    add(f"{target}.{alias.name}")
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            match = _LOADED_BY_NAME.match(node.value)
            if match:
                add(match.group(1))
        elif isinstance(node, ast.JoinedStr) and node.values:   # import_module(f"hydrahil.commands.{x}")
            head = node.values[0]
            if isinstance(head, ast.Constant) and str(head.value).startswith("hydrahil."):
                add(str(head.value).rstrip("."))
    found.discard(module)
    return found


def import_graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    """Module -> the modules of ``package`` (default: hydrahil) it imports."""
    modules = _modules(package)
    return {name: _imported(ast.parse(path.read_text(), str(path)), name, path.name == "__init__.py", modules,
                            package.name)
            for name, path in modules.items()}


def unit(module: str) -> str:
    """``hydrahil.controllers.pid`` -> ``controllers``; ``hydrahil.drives`` -> ``drives``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "hydrahil"


def unit_graph(graph) -> dict[str, dict[str, list[tuple[str, str]]]]:
    """Unit -> imported unit -> the module imports behind it."""
    units: dict[str, dict[str, list[tuple[str, str]]]] = {}
    for module, imported in graph.items():
        for target in imported:
            a, b = unit(module), unit(target)
            units.setdefault(a, {})
            if a != b and "hydrahil" not in (a, b):
                units[a].setdefault(b, []).append((module, target))
    return units


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the directed graph ``edges`` as ``[a, b, ..., a]``, or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt):], nxt]
            if nxt not in state:
                cycle = visit(nxt)
                if cycle:
                    return cycle
        stack.pop()
        state[node] = 2
        return None

    for start in sorted(edges):
        if start not in state:
            cycle = visit(start)
            if cycle:
                return cycle
    return None


def _explain(cycle, units) -> str:
    steps = []
    for a, b in itertools.pairwise(cycle):
        why = ", ".join(f"{m} imports {t}" for m, t in sorted(units[a][b])[:3])
        steps.append(f"  {a} -> {b}   ({why})")
    return "\n".join(steps)


def test_no_import_cycle_between_subpackages():
    units = unit_graph(import_graph())
    cycle = find_cycle({a: set(targets) for a, targets in units.items()})
    assert cycle is None, ("import cycle between subpackages of hydrahil: " + " -> ".join(cycle)
                           + "\n" + _explain(cycle, units)
                           + "\nmove the code to the layer it belongs to (see LAYERS in tests/test_layers.py)")


def test_no_import_cycle_between_modules():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle between modules of hydrahil: " + " -> ".join(cycle)


def test_imports_go_down_the_declared_layers():
    layer = {name: level for level, names in enumerate(LAYERS) for name in names}
    units = unit_graph(import_graph())
    unknown = sorted(set(units) - set(layer) - {"hydrahil"})
    assert not unknown, (f"hydrahil.{', hydrahil.'.join(unknown)} not in LAYERS of tests/test_layers.py: "
                         "add each to the layer it belongs to")
    upward = [f"  {a} (layer {layer[a]}) -> {b} (layer {layer[b]}): "
              + ", ".join(f"{m} imports {t}" for m, t in sorted(why)[:3])
              for a, targets in sorted(units.items()) for b, why in sorted(targets.items())
              if layer[b] >= layer[a]]
    assert not upward, "imports against the layer order of tests/test_layers.py:\n" + "\n".join(upward)


def test_no_import_cycle_between_bench_modules():
    """The benchmarks (``bench/``) import one way too: shared helpers below the phases and the
    entry point that runs them."""
    graph = import_graph(BENCH)
    assert "bench.progress" in graph["bench.__main__"]
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle between modules of bench: " + " -> ".join(cycle)


def test_graph_sees_every_kind_of_import():
    """The checks above are only as good as the graph: lazy, relative and by-name imports count."""
    graph = import_graph()
    assert "hydrahil.plants.valve_cylinder" in graph["hydrahil.controllers.robust_pi"]      # top-level
    assert "hydrahil.lockstep_run" in graph["hydrahil.gain_search"]                        # in a function
    assert "hydrahil.controllers.pid" in graph["hydrahil.drives"]                          # "module:Class"
    assert "hydrahil.commands" in graph["hydrahil.cli"]                                    # import_module(f"...")
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None
