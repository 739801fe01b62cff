"""C functions called by their address from the compiled loop.

:func:`ccall` is a Python stub; :func:`register_calls` gives it machine code (a numba
intrinsic: the address cast to a pointer to a function of the arguments' types, then an
indirect call), so the addresses - an FMU's functions that FMPy loaded, the C library's
``clock_gettime`` - are values the loop receives, never constants of its machine code, and
the loop stays cached on disk for every FMU and run.
"""
from __future__ import annotations

from hydrahil.jit import jitable

_registered = False


def ccall(function: int, arguments: tuple) -> int:
    """``function(*arguments)``, the C function at address ``function``, its int status: each
    integer argument (a pointer, a count, an FMI Boolean) passed as a 64-bit integer, each float
    as a double, as the C calling convention takes them in the callee's narrower types."""
    raise NotImplementedError("called from the compiled loop only")


def register_calls() -> None:
    """Give :func:`ccall` its machine code (a numba intrinsic: an indirect call through the
    address); once per process, before the loop is compiled or loaded."""
    global _registered
    if _registered:
        return
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic, overload

    @intrinsic
    def indirect(typingctx, function, arguments):
        def codegen(context, builder, signature, args):
            kinds = signature.args[1]
            values = cgutils.unpack_tuple(builder, args[1], len(kinds))
            passed = [context.cast(builder, value, kind, types.float64 if isinstance(kind, types.Float) else types.int64)
                      for value, kind in zip(values, kinds, strict=True)]
            callee = ir.FunctionType(ir.IntType(32), [value.type for value in passed])
            return builder.call(builder.inttoptr(args[0], callee.as_pointer()), passed)
        return types.int32(types.int64, arguments), codegen

    @overload(ccall)
    def _ccall(function, arguments):
        def impl(function, arguments):
            return indirect(function, arguments)
        return impl

    _registered = True


@jitable(inline=True)
def call_values(function: int, component: int, refs: int, n: int, values: int, fmi3: bool) -> int:
    """``function(component, refs, n, values[, n])``: fmi2SetReal / fmi2GetReal, or with FMI 3.0's
    second count fmi3SetFloat64 / fmi3GetFloat64; its status."""
    if fmi3:
        return ccall(function, (component, refs, n, values, n))
    return ccall(function, (component, refs, n, values))
