"""A whole machine's hydraulics: N functions (cylinders, motors) behind valve sections with
pressure compensators on one pump, relief valves and the LS signal network.

Modules: :mod:`.parameters` (what a machine is), :mod:`.presets` (an excavator, a tractor),
:mod:`.layout` (the flat arrays the compiled physics reads), :mod:`.hydraulics` (sections,
compensators, pump controller, valves), :mod:`.linkage` (the excavator's planar linkage),
:mod:`.model` (right-hand side and held interval), :mod:`.readings` (sensors and sections'
flows beside the physics), :mod:`.rest` (the state at rest),
:mod:`.plant` (the :class:`~hydrahil.plants.base.Plant`), :mod:`.cycle` (operator profiles),
:mod:`.run` (a run without a bus), :mod:`.plot` (the digging-cycle figure).
"""
