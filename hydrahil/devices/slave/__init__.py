"""The services of the tick-driven CANopen slave (:mod:`hydrahil.devices.canopen_slave`),
one module each, as ``canopen`` splits them: :mod:`.nmt`, :mod:`.heartbeat`, :mod:`.sync`,
:mod:`.pdo`, :mod:`.sdo` (tracking the transfers canopen's server answers) and
:mod:`.emcy`; :mod:`.cob_id` holds the COB-ID fields they share, and :mod:`.local_node`
is the one place that touches canopen's private internals.
"""
