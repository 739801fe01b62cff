"""The rest bus: every message of a DBC that neither the emulated devices nor the ECU under
test send, sent by one node per sending node (``BU_``) as the DBC's attributes say.

:mod:`~hydrahil.restbus.timing` reads each message's send type, cycle and delays,
:mod:`~hydrahil.restbus.values` its start values, :mod:`~hydrahil.restbus.protection`
its E2E profile or plain counter and checksum, :mod:`~hydrahil.restbus.hooks` loads the
Python hooks, :mod:`~hydrahil.restbus.config` reads the binding's ``[rest_bus]`` table,
:mod:`~hydrahil.restbus.node` is the node that sends them and
:mod:`~hydrahil.restbus.build` makes the nodes of a DBC and :mod:`~hydrahil.restbus.setup`
those of a run (its DBC, its table, what its own nodes send).
"""
