"""Python hooks of the rest bus: ``module:function`` or ``path/to/file.py:function``.

A message hook is ``function(time, signals) -> signals`` (time since the start [s], the
message's signals [DBC units]; the signals it returns replace those of that name); a
checksum hook is ``function(data) -> int`` (the payload with the checksum signal at 0).
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path

from hydrahil.errors import ConfigError


def load_hook(text: object, where: str, base: Path | None = None) -> Callable:
    """The callable ``text`` names; a :class:`ConfigError` (prefixed ``where``) when it cannot be had.

    A file path is taken relative to ``base`` (the binding file's folder) when not absolute.
    """
    if not isinstance(text, str) or ":" not in text.strip(":"):
        raise ConfigError(f"{where}: hook {text!r} is not \"module:function\" or \"file.py:function\"")
    module_name, _, function_name = text.rpartition(":")
    try:
        if module_name.endswith(".py"):
            path = Path(module_name)
            path = path if path.is_absolute() or base is None else base / path
            if not path.is_file():
                raise ConfigError(f"{where}: hook file {path} not found")
            spec = importlib.util.spec_from_file_location(f"hydrahil_hook_{path.stem}", path)
            assert spec is not None and spec.loader is not None, "a .py file has a source loader"
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
        else:
            if base is not None and str(base) not in sys.path:
                sys.path.append(str(base))
            module = importlib.import_module(module_name)
    except ConfigError:
        raise
    except Exception as exc:  # any error of the hook's module while importing it
        raise ConfigError(f"{where}: hook {text}: cannot import {module_name}: {type(exc).__name__}: {exc}") from None
    function = getattr(module, function_name, None)
    if not callable(function):
        raise ConfigError(f"{where}: hook {text}: {module_name} has no function {function_name}")
    return function
