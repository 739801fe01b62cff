"""Which effect class carries out each kind of fault (the ``effect`` of its entry in
:data:`~hydrahil.faults.kinds.KINDS`)."""
from __future__ import annotations

from hydrahil.faults.base import Effect
from hydrahil.faults.kinds import KINDS
from hydrahil.faults.spec import FaultSpec

#: Kind name -> effect class.
EFFECTS = {name: kind.effect for name, kind in KINDS.items()}


def make_effect(spec: FaultSpec, bitrate: float | None = None, period_s: float = 1e-3) -> Effect:
    """The effect of ``spec``; a flood is sized for ``bitrate`` [bit/s] and a tick of ``period_s`` [s]."""
    return KINDS[spec.kind].effect.build(spec, bitrate, period_s)
