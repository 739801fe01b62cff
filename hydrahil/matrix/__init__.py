"""The CAN matrix: the DBC side of the bus (codec, E2E, CRC, units, bindings, topologies)."""
