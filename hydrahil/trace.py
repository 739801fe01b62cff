"""Labelled traces: rows of named columns, each with a unit and a role.

Every trace the nodes record is a :class:`LabelledTrace`; readers take columns by
name (``trace["PistonPosition"]``), never by position. The two layouts:

Controller (one row per law step)
    ``t`` [s]                      time since the reference started (role ``time``)
    ``reference:<signal>``         reference of each tracked axis, in the signal's unit
                                   (role ``reference``)
    ``<signal>`` [DBC unit]        each tracked signal as received and decoded
                                   (role ``measured``)
    ``<command>`` [DBC unit]       each command signal as sent (role ``command``)

Plant (one row per tick)
    ``t`` [s]                      time since the plant node started (role ``time``)
    ``<state>`` [SI]               each state of ``plant.state_names`` (role ``state``)
    ``<held command>`` [SI]        each input the plant holds from this tick on
                                   (``plant.held_command_names``, role ``input``)
    ``<signal>`` [DBC unit]        each sensor signal of the true state, before fault
                                   stages and quantisation; NaN while not sensed
                                   (role ``output``)
"""
from __future__ import annotations

from dataclasses import dataclass
from operator import itemgetter

import numpy as np

ROLES = ("time", "reference", "measured", "command", "state", "input", "output")
REFERENCE_PREFIX = "reference:"


@dataclass(frozen=True)
class Column:
    """One column: its name, unit (``""`` for none) and role (one of :data:`ROLES`)."""

    name: str
    unit: str
    role: str

    @property
    def label(self) -> str:
        """``name [unit]`` for axis labels and tables."""
        return f"{self.name} [{self.unit}]" if self.unit else self.name


def reference_name(signal: str) -> str:
    """Name of the reference column of the tracked ``signal``."""
    return REFERENCE_PREFIX + signal


class LabelledTrace:
    """Rows of floats under named, unit-carrying columns; the first column is the time.

    ``append(row)`` takes one tuple in column order and is a bare list append (the nodes
    call it every tick); reading converts the rows appended since the last read into the
    float array once; ``extend`` adds a whole array of rows.

    Parameters
    ----------
    columns : sequence of Column
        The first has role ``time``; names are unique.
    """

    def __init__(self, columns):
        self.columns = tuple(columns)
        if not self.columns or self.columns[0].role != "time":
            raise ValueError("the first column of a trace is its time")
        self._index = {c.name: i for i, c in enumerate(self.columns)}
        if len(self._index) != len(self.columns):
            raise ValueError(f"duplicate column names in {[c.name for c in self.columns]}")
        for c in self.columns:
            if c.role not in ROLES:
                raise ValueError(f"column {c.name}: role {c.role!r} is not one of {ROLES}")
        self._rows: list[tuple] = []  # appended since the last conversion into _array
        self.append = self._rows.append
        self._array = np.empty((0, len(self.columns)))
        self._array.flags.writeable = False

    def __getstate__(self) -> dict:
        # ``append`` is bound to this trace's row list: a copy (``copy.deepcopy`` takes bound
        # built-in methods as they are) or an unpickled trace binds its own
        state = self.__dict__.copy()
        del state["append"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.append = self._rows.append

    def __len__(self) -> int:
        return len(self._array) + len(self._rows)

    def extend(self, rows: np.ndarray) -> None:
        """Append the rows of a ``(n, columns)`` float array at once."""
        rows = np.asarray(rows, dtype=float).reshape(-1, len(self.columns))
        current = self.to_numpy()  # takes in the rows appended since the last read
        array = np.concatenate([current, rows]) if len(current) else rows.copy()
        array.flags.writeable = False
        self._array = array

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def column(self, name: str) -> Column:
        """The :class:`Column` called ``name``; KeyError naming the columns if none."""
        try:
            return self.columns[self._index[name]]
        except KeyError:
            raise KeyError(f"no column {name!r}; columns: {', '.join(self._index)}") from None

    def unit(self, name: str) -> str:
        """Unit of column ``name``."""
        return self.column(name).unit

    def label(self, name: str) -> str:
        """``name [unit]`` of column ``name``."""
        return self.column(name).label

    def names(self, role: str | None = None) -> tuple[str, ...]:
        """Column names of ``role`` (all when None), in column order."""
        if role is not None and role not in ROLES:
            raise ValueError(f"role {role!r} is not one of {ROLES}")
        return tuple(c.name for c in self.columns if role is None or c.role == role)

    def tracked(self) -> tuple[str, ...]:
        """Signals that have a reference column, one per axis, in axis order."""
        return tuple(n[len(REFERENCE_PREFIX):] for n in self.names("reference"))

    def to_numpy(self) -> np.ndarray:
        """All rows as a read-only ``(len, columns)`` float array (cached until the next append)."""
        if self._rows:
            new = np.array(self._rows, dtype=float).reshape(len(self._rows), len(self.columns))
            self._array = np.concatenate([self._array, new]) if len(self._array) else new
            self._array.flags.writeable = False  # columns are views of it
            del self._rows[:]  # in place: ``append`` is this list's
        return self._array

    def __getitem__(self, name: str) -> np.ndarray:
        """Column ``name`` as a read-only float array (a view of :meth:`to_numpy`)."""
        index = self._index.get(name)
        if index is None:
            self.column(name)  # raises naming the columns
        return self.to_numpy()[:, index]

    @property
    def time(self) -> np.ndarray:
        """The time column [s]."""
        return self[self.columns[0].name]

    def __repr__(self) -> str:
        return f"LabelledTrace({len(self)} rows: {', '.join(c.label for c in self.columns)})"


def values_of(names):
    """A fast ``mapping -> tuple`` of the values of ``names``, always a tuple."""
    names = tuple(names)
    if not names:
        return lambda mapping: ()
    if len(names) == 1:
        name = names[0]
        return lambda mapping: (mapping[name],)
    return itemgetter(*names)


def controller_trace(tracked: dict[str, str], commands: dict[str, str]) -> LabelledTrace:
    """Empty controller trace: ``tracked`` and ``commands`` map signal names to DBC units."""
    return LabelledTrace([Column("t", "s", "time"),
                          *(Column(reference_name(n), u, "reference") for n, u in tracked.items()),
                          *(Column(n, u, "measured") for n, u in tracked.items()),
                          *(Column(n, u, "command") for n, u in commands.items())])


def plant_trace(states: dict[str, str], held: dict[str, str], outputs: dict[str, str]) -> LabelledTrace:
    """Empty plant trace: each dict maps names to units (states and held inputs SI, outputs DBC)."""
    return LabelledTrace([Column("t", "s", "time"),
                          *(Column(n, u, "state") for n, u in states.items()),
                          *(Column(n, u, "input") for n, u in held.items()),
                          *(Column(n, u, "output") for n, u in outputs.items())])
