"""A whole machine on one J1939 bus.

The emulated machine (the plant side): :mod:`.emulator` builds it for a preset, its
hydraulics node and views in :mod:`.emulator_hydraulics`, its faults in
:mod:`.emulator_faults`, the nodes as one wall-clock node in :mod:`.emulator_group`, and a
scripted section commander for lockstep runs in :mod:`.emulator_commander`.
"""
