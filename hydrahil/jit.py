"""Compiled arithmetic (plant physics, lockstep loop): numba where it is installed and enabled.

A plant's physics over one held-input interval is written once, as plain Python on
floats and tuples (the subset numba compiles). :class:`Kernel` runs it compiled with
``numba.njit`` (machine code cached on disk, loaded once per process) or, where numba
is missing, disabled (``HYDRAHIL_JIT=0``) or fails, as the same Python function: both
paths do the same arithmetic in the same order. A kernel runs as Python for its first
:data:`PYTHON_CALLS` calls (short runs never load numba), then compiled. A failed
import or compilation falls back to Python with one ``warning:`` line on stderr.

Functions a kernel calls are marked :func:`jitable`; they stay plain Python functions
and are registered with numba only when a kernel is first compiled.
"""
from __future__ import annotations

import hashlib
import os
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Generic, TypeVar, overload

#: Environment variable: ``0`` (or ``false``, ``no``, ``off``) runs every kernel as Python.
ENV = "HYDRAHIL_JIT"
#: Environment variable: calls each kernel runs as Python before it is compiled (default
#: :data:`PYTHON_CALLS`); 0 compiles at the first call.
AFTER_ENV = "HYDRAHIL_JIT_AFTER"
#: Loading numba and a cached kernel costs a process about 0.4 s, as much as about 10^4
#: held intervals of the Python path save compiled (10 s simulated at 1 kHz): a shorter
#: run never pays it, a longer one at most twice over (both paths give the same numbers,
#: so a run may change path between two calls).
PYTHON_CALLS = 10_000
#: numba's own variable for its cache directory; when set, kernels are cached there.
CACHE_ENV = "NUMBA_CACHE_DIR"

_R = TypeVar("_R")
_R_co = TypeVar("_R_co", covariant=True)

_helpers: list[tuple[Callable[..., object], str]] = []
_registered: set[Callable[..., object]] = set()
_kernels: list[Kernel[object]] = []
_resolving = threading.RLock()
_warned = False


def jit_enabled() -> bool:
    """Whether kernels may be compiled (``HYDRAHIL_JIT`` not set to 0/false/no/off)."""
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "false", "no", "off")


def python_calls() -> int:
    """Calls a kernel runs as Python before compiling: ``HYDRAHIL_JIT_AFTER`` or :data:`PYTHON_CALLS`."""
    try:
        return max(0, int(os.environ.get(AFTER_ENV, PYTHON_CALLS)))
    except ValueError:
        return PYTHON_CALLS


# A helper keeps its return type, not its parameters: kernels call helpers with unpacked
# state tuples followed by more arguments (``f(*state, u)``), which mypy cannot map to
# parameters.
@overload
def jitable(fn: Callable[..., _R], *, inline: bool = False) -> Callable[..., _R]: ...
@overload
def jitable(fn: None = None, *, inline: bool = False) -> Callable[[Callable[..., _R]], Callable[..., _R]]: ...


def jitable(fn: Callable[..., _R] | None = None, *,
            inline: bool = False) -> Callable[..., _R] | Callable[[Callable[..., _R]], Callable[..., _R]]:
    """Mark ``fn`` as callable from a kernel; it is returned unchanged.

    ``inline``: numba inlines its body into each caller (``inline="always"``), so that the
    caller's loop sees through the call and its arguments are not passed at every call;
    for small per-frame helpers called in a hot loop (compiles slower).
    """
    def mark(f: Callable[..., _R]) -> Callable[..., _R]:
        _helpers.append((f, "always" if inline else "never"))
        return f
    return mark if fn is None else mark(fn)


def cache_dir() -> Path | None:
    """A writable directory for numba's cache: ``$XDG_CACHE_HOME/hydrahil/numba`` (default
    ``~/.cache``), else one in the temporary directory; None when neither can be made.

    Independent of where the package is installed, so a read-only install (a wheel in a
    system site-packages, root in CI) caches too. numba keeps the entries of each source
    directory apart and checks each source file's time stamp.
    """
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    for candidate in (Path(base) / "hydrahil" / "numba", Path(tempfile.gettempdir()) / f"hydrahil-numba-{uid}"):
        try:
            candidate.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(candidate, os.W_OK | os.X_OK):
            return candidate
    return None


def sources_fingerprint() -> str:
    """Hash of the sources that compiled code is built from, and numba's version: the cache
    subdirectory.

    The sources are this module and every module defining a :func:`jitable` helper or a
    :class:`Kernel`. numba checks only the time stamp of the file that defines a kernel,
    not of the helpers it calls from other files nor its own options; a changed source
    starts a fresh cache.
    """
    import inspect
    from importlib.metadata import PackageNotFoundError, version

    functions = [helper for helper, _ in _helpers] + [kernel.pure for kernel in _kernels]
    sources = {Path(__file__).resolve()} | {Path(inspect.getfile(fn)).resolve() for fn in functions}
    digest = hashlib.sha1()
    for source in sorted(sources):
        digest.update(source.name.encode() + b"\0" + source.read_bytes())
    try:
        digest.update(version("numba").encode())
    except PackageNotFoundError:
        pass
    return digest.hexdigest()[:16]


def _warn(reason: str) -> None:
    global _warned
    if not _warned:
        print(f"warning: compiled plant physics unavailable ({reason}); running it as Python, "
              "same results, slower", file=sys.stderr)
        _warned = True


def _compile(fn: Callable[..., _R], signature: str | None, **options: bool) -> Callable[..., _R]:
    """``fn`` compiled by numba for ``signature`` with ``options`` of ``numba.njit`` (loaded
    from the cache when there).

    The cache lives in :func:`cache_dir` under :func:`sources_fingerprint`, unless
    ``NUMBA_CACHE_DIR`` names another; with no writable directory nothing is cached.
    """
    import numba
    from numba.core import config
    from numba.extending import register_jitable

    for helper, inline in _helpers:
        if helper not in _registered:
            register_jitable(inline=inline)(helper)
            _registered.add(helper)

    def njit(cache: bool) -> Callable[..., _R]:
        return numba.njit(signature, cache=cache, **options)(fn)  # type: ignore[call-overload]  # numba's stubs lack its private options (_nrt)

    if os.environ.get(CACHE_ENV):
        return njit(cache=True)
    directory = cache_dir()
    if directory is None:
        return njit(cache=False)
    # numba.core.config sets its options from the environment in a function (by globals()),
    # so they are not module attributes to a type checker
    saved = getattr(config, "CACHE_DIR")  # noqa: B009 - not an attribute to mypy
    setattr(config, "CACHE_DIR", str(directory / sources_fingerprint()))  # noqa: B010 - read at cache set-up
    try:
        return njit(cache=True)
    finally:
        setattr(config, "CACHE_DIR", saved)  # noqa: B010 - not an attribute to mypy


class Kernel(Generic[_R_co]):
    """One plant function run compiled where possible, else as the Python function.

    Parameters
    ----------
    fn : callable
        The Python function (floats, tuples of floats, ints and bools in and out).
    signature : str
        Its numba argument types, e.g. ``"(float64, UniTuple(float64, 3))"``.

    Attributes
    ----------
    pure : callable
        ``fn`` itself.
    compile_s : float or None
        Wall time the first call spent importing numba and compiling or loading ``fn`` [s].
    """

    def __init__(self, fn: Callable[..., _R_co], signature: str):
        self.pure = fn
        self.signature = signature
        self.compile_s: float | None = None
        self._impl: Callable[..., _R_co] | None = None
        self._python_calls_left: int | None = None
        self.__doc__ = fn.__doc__
        _kernels.append(self)

    @property
    def compiled(self) -> bool:
        """Whether calls run machine code (resolving the kernel if not done yet)."""
        return self.resolve() is not self.pure

    def resolve(self) -> Callable[..., _R_co]:
        """The callable this kernel runs: compiled once per process, or the Python function.

        Threads resolving at once wait for the first (blocked, not holding the GIL).
        """
        with _resolving:
            if self._impl is None:
                impl = self.pure
                if jit_enabled():
                    start = time.perf_counter()
                    try:
                        impl = _compile(self.pure, self.signature)
                    except Exception as exc:  # ImportError, numba's typing and lowering errors
                        _warn(f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}".rstrip(": "))
                    self.compile_s = time.perf_counter() - start
                self._impl = impl
        return self._impl

    def reset(self) -> None:
        """Forget the resolution: the next calls decide again (after ``HYDRAHIL_JIT`` changed)."""
        self._impl = None
        self._python_calls_left = None

    def __call__(self, *args: float | tuple[float, ...]) -> _R_co:
        impl = self._impl
        if impl is None:
            if self._python_calls_left is None:
                self._python_calls_left = python_calls() if jit_enabled() else 0
            if self._python_calls_left > 0:
                self._python_calls_left -= 1
                return self.pure(*args)
            impl = self.resolve()
        try:
            return impl(*args)
        except (ArithmeticError, ValueError):
            raise
        except Exception as exc:
            if impl is self.pure:
                raise
            _warn(f"{type(exc).__name__} in {self.pure.__name__}")
            self._impl = self.pure
            return self.pure(*args)


def kernels() -> list[Kernel[object]]:
    """Every kernel defined so far (one per imported plant model)."""
    return list(_kernels)


def resolve_kernels() -> None:
    """Compile (or load) every kernel defined so far now: what a real-time run does before its
    clock starts, so that no call in it waits for numba."""
    for kernel in _kernels:
        kernel.resolve()


def reset_kernels() -> None:
    """:meth:`Kernel.reset` every kernel."""
    for kernel in _kernels:
        kernel.reset()


@jitable
def larger(a: float, b: float) -> float:
    """``max(a, b)`` as Python gives it (``a`` unless ``b > a``), compiled alike."""
    return b if b > a else a


@jitable
def smaller(a: float, b: float) -> float:
    """``min(a, b)`` as Python gives it (``a`` unless ``b < a``), compiled alike."""
    return b if b < a else a
