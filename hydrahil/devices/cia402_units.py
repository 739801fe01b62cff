"""The velocity unit of a CiA 402 drive: hydrahil's 0.1 rpm, or the one its factor group makes.

A drive whose object dictionary has the factor group counts velocities (0x60FF, 0x606C,
0x607F) in position user units per second and accelerations (0x6083-0x6085) in those
per second: the feed constant 0x6092 (feed per shaft revolution) over the gear ratio
0x6091 (motor per shaft revolutions) makes the position unit where the two are not both
1:1, else the position encoder resolution 0x608F (increments per motor revolution) where
it is more than 1. Without such a factor group (makers' files often give 1:1 throughout)
the unit is hydrahil's own: 0.1 rpm, accelerations in rpm/s. The emulated drive and the
master use the same :func:`drive_units`, on the store and over SDO.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

POSITION_RESOLUTION, GEAR_RATIO, FEED_CONSTANT = 0x608F, 0x6091, 0x6092
FACTOR_GROUP = (POSITION_RESOLUTION, 0x6090, GEAR_RATIO, FEED_CONSTANT)

#: Reads an object as an integer, None where the drive has none.
Reader = Callable[[int, int], int | None]


@dataclass(frozen=True)
class DriveUnits:
    """Velocity and acceleration units of a drive: rpm per velocity increment, rpm/s per
    acceleration increment."""

    rpm: float = 0.1
    rpm_per_s: float = 1.0


#: hydrahil's own units (the shipped drive, and any without a factor group).
OWN_UNITS = DriveUnits()


def _ratio(read: Reader, index: int) -> float | None:
    """sub 1 / sub 2 of ``index``; None where absent or zero."""
    top, bottom = read(index, 1), read(index, 2)
    return top / bottom if top and bottom else None


def drive_units(read: Reader) -> DriveUnits:
    """The units of the drive whose objects ``read`` gives."""
    feed, gear = _ratio(read, FEED_CONSTANT), _ratio(read, GEAR_RATIO) or 1.0
    resolution = _ratio(read, POSITION_RESOLUTION) or 1.0
    if feed is not None and (feed, gear) != (1.0, 1.0):
        units_per_motor_rev = feed / gear
    elif resolution > 1.0:
        units_per_motor_rev = resolution
    else:
        return OWN_UNITS
    rpm = 60.0 / units_per_motor_rev
    return DriveUnits(rpm, rpm)
