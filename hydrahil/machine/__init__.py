"""The whole machine on one J1939 bus: the emulated machine's devices and the machine controller."""
