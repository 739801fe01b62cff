"""Units in an exported FMU's ``modelDescription.xml``.

pythonfmu writes variables without units (pythonfmu3 without display units); this adds,
for FMI 2.0 and 3.0 alike, a ``<UnitDefinitions>`` element (each SI unit with its
``<BaseUnit>`` exponents and the CAN units as ``<DisplayUnit>``), the ``unit`` and
``displayUnit`` of every variable, and start values written exactly (``repr``). In the
model structure, no output depends directly on an input (``dependencies=""``: a step
holds its inputs and the outputs are sampled after it), and FMI 2.0's
``<InitialUnknowns>``, which pythonfmu leaves out, lists the outputs.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET

from hydrahil.fmu_export.interface import PlantInterface
from hydrahil.fmu_export.si_units import BASE_UNITS, base_exponents

#: Elements that come before ``<UnitDefinitions>`` in both schemas.
_BEFORE_UNITS = ("ModelExchange", "CoSimulation", "ScheduledExecution")


def with_units(xml: bytes, interface: PlantInterface) -> bytes:
    """``xml`` (a ``modelDescription.xml``) with the units of ``interface``'s variables."""
    root = ET.fromstring(xml)
    variables = {v.name: v for v in interface.variables}
    model_variables = root.find("ModelVariables")
    for element in () if model_variables is None else model_variables:
        variable = variables.get(element.get("name", ""))
        if variable is None:
            continue
        typed = element.find("Real") if element.tag == "ScalarVariable" else element   # FMI 2.0 / 3.0
        assert typed is not None, f"variable {variable.name} has no Real element"
        typed.set("unit", variable.unit)
        if variable.display_unit:
            typed.set("displayUnit", variable.display_unit)
        if variable.start is not None:
            typed.set("start", repr(variable.start))
    _declare_structure(root)
    position = max(i for i, child in enumerate(root) if child.tag in _BEFORE_UNITS) + 1
    root.insert(position, unit_definitions(interface))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def unit_definitions(interface: PlantInterface) -> ET.Element:
    """``<UnitDefinitions>``: every unit of ``interface`` with its base units and display units."""
    displays: dict[str, dict[str, float]] = {}
    for v in interface.variables:
        shown = displays.setdefault(v.unit, {})
        if v.display_unit:
            shown[v.display_unit] = v.display_factor
    definitions = ET.Element("UnitDefinitions")
    for unit, shown in displays.items():
        element = ET.SubElement(definitions, "Unit", name=unit)
        exponents = base_exponents(unit)
        ET.SubElement(element, "BaseUnit", {name: str(exponents[name]) for name in BASE_UNITS if name in exponents})
        for name, factor in shown.items():
            ET.SubElement(element, "DisplayUnit", name=name, factor=repr(factor))
    return definitions


def _declare_structure(root: ET.Element) -> None:
    """Outputs without direct feedthrough; FMI 2.0's initial unknowns (the outputs)."""
    structure = root.find("ModelStructure")
    assert structure is not None, "modelDescription.xml has no ModelStructure"
    if root.get("fmiVersion", "").startswith("2"):
        outputs = structure.find("Outputs")
        unknowns = list(outputs) if outputs is not None else []
        for unknown in unknowns:
            unknown.set("dependencies", "")
        if unknowns and structure.find("InitialUnknowns") is None:
            initial = ET.SubElement(structure, "InitialUnknowns")
            for unknown in unknowns:
                ET.SubElement(initial, "Unknown", index=unknown.get("index", ""))
    else:
        for output in structure.findall("Output"):
            output.set("dependencies", "")
