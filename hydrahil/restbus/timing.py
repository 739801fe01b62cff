"""When a rest-bus message is sent: its send type, cycle and delays from the DBC's attributes.

Vector's interaction layer reads ``GenMsgSendType`` (an enumeration whose names vary from
DBC to DBC), ``GenMsgCycleTime``, ``GenMsgCycleTimeFast`` (the cycle of an active
``IfActive`` message), ``GenMsgDelayTime`` (the shortest gap between two frames of an
on-change message) and ``GenMsgStartDelayTime`` (the first frame after the start), all in
ms. A send type that names nothing (``NoMsgSendType``, ``NotUsed``, none at all) is cyclic
when the message has a cycle time, else the message is not sent.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from cantools.database.can import Database, Message, Signal

from hydrahil.errors import ConfigError

#: Send types a ``[rest_bus]`` table may name, and what each does.
SEND_TYPES = ("cyclic", "on-change", "cyclic-if-active", "cyclic+on-change")
#: ``GenMsgSendType`` names (lower case, without ``_``) by what they mean.
_CYCLIC = {"cyclic", "cyclicx", "periodic"}
_ON_CHANGE = {"spontaneous", "onchange", "onwrite", "event", "onchangewithrepetition", "onwritewithrepetition",
              "spontanwithdelay", "spontaneouswithdelay", "onrequest"}
_IF_ACTIVE = {"ifactive", "cyclicifactive", "ifactivewithrepetition", "cyclicifactivefast"}
_CYCLIC_ON_CHANGE = {"cyclicandspontaneous", "cyclicandspontanwithdelay", "cyclicandonchange",
                     "cyclicandspontaneouswithdelay", "cyclicifactiveandspontaneous", "cyclicifactiveandspontanwd"}


@dataclass(frozen=True)
class Timing:
    """When one message is sent.

    Attributes
    ----------
    cyclic : bool
        Sent every ``cycle_s``.
    if_active : bool
        Sent every ``cycle_s`` only while one of its signals differs from its inactive value.
    on_change : bool
        Sent when its values change, at most every ``delay_s``.
    cycle_s, delay_s, start_delay_s : float
        Cycle, shortest gap between two frames of an on-change message, first frame after
        the start [s].
    send_type : str
        The DBC's ``GenMsgSendType`` (or the ``[rest_bus]`` override) as written.
    """

    cyclic: bool
    if_active: bool
    on_change: bool
    cycle_s: float
    delay_s: float
    start_delay_s: float
    send_type: str

    def spans_ms(self) -> list[int]:
        """Every time of this timing in whole ms (the node's tick divides each)."""
        return [round(v * 1e3) for v in (self.cycle_s, self.delay_s, self.start_delay_s) if v > 0]


def attribute(database: Database, owner: Message | Signal, name: str) -> Any:
    """The value of attribute ``name`` of ``owner`` (a message or signal), else the DBC's
    default, else None; an enumeration's index as its name."""
    attributes = owner.dbc.attributes if owner.dbc is not None else {}
    definitions = database.dbc.attribute_definitions if database.dbc is not None else {}
    value: Any
    if name in attributes:
        value = attributes[name].value
    elif name in definitions:
        value = definitions[name].default_value
    else:
        return None
    definition = definitions.get(name)
    choices = definition.choices if definition is not None else None
    if choices and isinstance(value, int) and not isinstance(value, bool) and 0 <= value < len(choices):
        return choices[value]
    return value


def _ms(value: object) -> float:
    try:
        return max(float(value or 0), 0.0) * 1e-3  # type: ignore[arg-type]  # checked: a bad value is 0
    except (TypeError, ValueError):
        return 0.0


def message_timing(database: Database, message: Message, send_type: str | None = None,
                   cycle_ms: float | None = None, default_cycle_ms: float | None = None) -> Timing | None:
    """The :class:`Timing` of ``message``; None when it is not sent (no cycle time, no send type).

    ``send_type`` (one of :data:`SEND_TYPES`) and ``cycle_ms`` override the DBC's;
    ``default_cycle_ms`` is the cycle of a message whose DBC gives none.
    """
    dbc_type = attribute(database, message, "GenMsgSendType")
    written = str(send_type if send_type is not None else (dbc_type or ""))
    cycle_s = _ms(cycle_ms if cycle_ms is not None else (message.cycle_time or default_cycle_ms))
    fast_s = _ms(attribute(database, message, "GenMsgCycleTimeFast"))
    delay_s = _ms(attribute(database, message, "GenMsgDelayTime"))
    start_s = _ms(attribute(database, message, "GenMsgStartDelayTime"))
    key = written.lower().replace("_", "")
    if send_type is not None:
        cyclic, active, change = {"cyclic": (True, False, False), "on-change": (False, False, True),
                                  "cyclic-if-active": (False, True, False),
                                  "cyclic+on-change": (True, False, True)}[send_type]
    elif key in _IF_ACTIVE:
        cyclic, active, change = False, True, False
    elif key in _ON_CHANGE:
        cyclic, active, change = False, False, True
    elif key in _CYCLIC_ON_CHANGE:
        cyclic, active, change = "ifactive" not in key, "ifactive" in key, True
    else:  # cyclic, or a name that says nothing: cyclic when there is a cycle time
        cyclic, active, change = True, False, False
    if active and fast_s > 0 and cycle_ms is None:
        cycle_s = fast_s
    if (cyclic or active) and cycle_s <= 0:
        if not change:
            return None
        cyclic = active = False
    return Timing(cyclic, active, change, cycle_s, delay_s, start_s, written or "none")


def check_send_type(text: object, where: str) -> str:
    """``text`` if it is one of :data:`SEND_TYPES`, else a :class:`ConfigError`."""
    if text not in SEND_TYPES:
        raise ConfigError(f"{where}: send_type must be one of {', '.join(SEND_TYPES)}, got {text!r}")
    return str(text)
