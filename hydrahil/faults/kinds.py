"""The fault kinds: one entry each, with everything the rest of the package reads of it.

An entry names the kind and its family (``sensor``, ``frame``, ``plant`` or ``flood``:
where in the loop it acts), says what it does and what must follow
(``docs/safety.md``), declares its options with type, unit, default and range, and
names the :class:`~hydrahil.faults.base.Effect` class that carries it out. The
reaction flags feed :mod:`hydrahil.faults.reactions`: ``outage`` when every frame it
hits stays away from the receiver, ``rejected_as`` the receiver's rejection reason of
each frame it mangles. Adding a kind is adding an entry here (and its effect class).
"""
from __future__ import annotations

from dataclasses import dataclass

from hydrahil.faults import actuator, frames, sensor
from hydrahil.faults.base import Effect
from hydrahil.faults.flood import Flood
from hydrahil.faults.options import REQUIRED, Option


@dataclass(frozen=True)
class Kind:
    """One kind of fault.

    Attributes
    ----------
    name : str
        Name on the command line and in scenario files.
    family : str
        ``sensor``, ``frame``, ``plant`` or ``flood``.
    doc : str
        What it does.
    effect : type
        The :class:`~hydrahil.faults.base.Effect` subclass that carries it out.
    reaction : str
        The reaction expected of the loop, in words.
    options : tuple of Option
    outage : bool
        Every frame it hits is kept from the receiver (a drop at rate 1, a delay, ...).
    rejected_as : str or None
        Reason the receiver rejects (and counts) each frame it hits (``crc``, ...).
    """

    name: str
    family: str
    doc: str
    effect: type[Effect]
    reaction: str
    options: tuple[Option, ...] = ()
    outage: bool = False
    rejected_as: str | None = None


def _signal(doc="sensor signal it acts on (DBC name)"):
    return Option("signal", str, REQUIRED, doc)


_SENDER = Option("sender", str, "plant", "node whose transmissions it hits", choices=("plant", "controller"))
_MESSAGE = Option("message", str, None, "only this message (DBC name; default: every message the sender sends)")
_SEED = Option("seed", int, 0, "seed of the random draws", low=0, high=2**32 - 1)
_PUBLISHED = "published as read; the loop keeps running (no fail-safe, no stale controller)"
_LOST = ("receiver times out when the frames stay away long enough (plant fail-safe after N "
         "cycles, controller stale after S); recovers when they return")
_REJECTED = "receiver rejects and counts each frame; " + _LOST
_PLANT = "applied at once; the loop keeps running"

KINDS: dict[str, Kind] = {k.name: k for k in (
    Kind("stuck", "sensor", "the reading stays at one value", sensor.Stuck, _PUBLISHED,
         (_signal(), Option("value", float, None, "reading held [DBC unit] (default: the reading at the start)"))),
    Kind("offset", "sensor", "a constant is added to the reading", sensor.Offset, _PUBLISHED,
         (_signal(), Option("value", float, REQUIRED, "offset [DBC unit]"))),
    Kind("drift", "sensor", "an offset growing linearly from zero at the start", sensor.Drift, _PUBLISHED,
         (_signal(), Option("rate", float, REQUIRED, "drift rate [DBC unit/s]"))),
    Kind("noise", "sensor", "seeded Gaussian noise is added to the reading", sensor.Noise, _PUBLISHED,
         (_signal(), Option("sigma", float, REQUIRED, "standard deviation [DBC unit]", low=0.0, above=True), _SEED)),
    Kind("saturation", "sensor", "the reading is clipped to [low, high]", sensor.Saturation, _PUBLISHED,
         (_signal(), Option("low", float, None, "lower limit [DBC unit]"),
          Option("high", float, None, "upper limit [DBC unit]"))),
    Kind("dropout", "sensor", "the message carrying the signal is not sent (the sensor falls silent)",
         frames.Dropout, "controller stale after S cycles, zero command; recovers when frames return",
         (_signal(),), outage=True),
    Kind("drop", "frame", "frames are lost (every frame at rate 1: a burst)", frames.Drop,
         "at rate 1 as any outage: " + _LOST + "; below 1 the receiver counts the loss",
         (_SENDER, _MESSAGE, Option("rate", float, 1.0, "probability a frame is lost [-]", low=0.0, high=1.0,
                                    above=True), _SEED), outage=True),
    Kind("delay", "frame", "frames leave late, in order (a stalled transmit queue)", frames.Delay, _LOST,
         (_SENDER, _MESSAGE, Option("ms", float, REQUIRED, "extra delay [ms]", low=0.0, high=10_000.0, above=True)),
         outage=True),
    Kind("duplicate", "frame", "every frame is sent twice", frames.Duplicate,
         "the copy is rejected as a repeated counter; the loop keeps running", (_SENDER, _MESSAGE),
         rejected_as="counter"),
    Kind("freeze-counter", "frame", "the E2E alive counter stops (CRC still right)", frames.FreezeCounter,
         _REJECTED, (_SENDER, _MESSAGE), outage=True, rejected_as="counter"),
    Kind("bad-crc", "frame", "the E2E CRC byte is wrong", frames.BadCrc, _REJECTED, (_SENDER, _MESSAGE),
         outage=True, rejected_as="crc"),
    Kind("wrong-dlc", "frame", "frames carry the wrong number of data bytes", frames.WrongDlc, _REJECTED,
         (_SENDER, _MESSAGE, Option("dlc", int, None, "data bytes sent (default: one fewer than the DBC length)",
                                    low=0, high=8)), outage=True, rejected_as="length"),
    Kind("bus-off", "frame", "the interface refuses to send (python-can CanOperationError)", frames.BusOff,
         "the sender counts send errors and keeps running; " + _LOST,
         (_SENDER, Option("error", str, "bus-off", "what the interface reports", choices=("bus-off", "enobufs"))),
         outage=True),
    Kind("stuck-spool", "plant", "the actuator ignores commands and fail-safe (stays where it is)",
         actuator.StuckSpool, _PLANT),
    Kind("leakage", "plant", "internal leakage across the piston is added", actuator.Leakage, _PLANT,
         (Option("Cl", float, REQUIRED, "added leakage coefficient [m^3/(s Pa)]", low=0.0, high=1e-9, above=True),)),
    Kind("supply-drop", "plant", "the supply pressure falls", actuator.SupplyDrop, _PLANT,
         (Option("Ps", float, REQUIRED, "supply pressure during the fault [Pa]", low=0.0, high=1e8, above=True),)),
    Kind("load-step", "plant", "the external load force changes", actuator.LoadStep, _PLANT,
         (Option("F0", float, REQUIRED, "load force during the fault [N]", low=-1e6, high=1e6),)),
    Kind("non-finite", "plant", "one plant state becomes NaN (a diverging model)", actuator.NonFinite,
         "plant FAULT at once with FaultNonFinite and a message naming the state, latched; controller stale",
         (Option("state", str, None, "state name (default: the first state)"),)),
    Kind("flood", "flood", "a babbling node sends back-to-back frames at high priority", Flood,
         "at load 1 on an arbitrated bus the loop starves (fail-safe, stale) and recovers after; "
         "at load <= 0.5 the loop keeps running",
         (Option("id", int, 0, "CAN ID of the flood (0 wins every arbitration)", low=0, high=0x7FF),
          Option("load", float, 1.0, "share of the bus it asks for [-]", low=0.0, high=1.0, above=True))),
)}


def _option_cell(option: Option) -> str:
    text = option.doc
    if option.choices:
        text += f"; {', '.join(f'`{c}`' for c in option.choices)}"
    elif option.low is not None or option.high is not None:
        text += f"; {option.interval()}"
    if option.default is not REQUIRED and option.default is not None:
        text += f"; default `{option.default}`" if isinstance(option.default, str) else \
            f"; default {option.default:g}"
    return f"`{option.name}` ({text})"


def markdown_table() -> str:
    """The kinds as the Markdown table of ``docs/safety.md`` (kind, options, what it does, reaction)."""
    rows = ["| kind | family | options | what it does | expected reaction |", "|---|---|---|---|---|"]
    rows += [f"| `{k.name}` | {k.family} | {'<br>'.join(_option_cell(o) for o in k.options)} | {k.doc} | {k.reaction} |"
             for k in KINDS.values()]
    return "\n".join(rows)
