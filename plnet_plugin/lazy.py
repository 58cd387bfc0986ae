"""Lazy public names for a package's ``__init__``: import a module only when its name is used."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping


def lazy_exports(package: str, exports: Mapping[str, str], namespace: dict) -> tuple[Callable, Callable]:
    """Module-level ``__getattr__`` and ``__dir__`` serving ``exports`` {name: module} lazily.

    The first access imports the defining module and caches the value in ``namespace`` (the
    package's ``globals()``), so later accesses are plain attribute lookups.
    """
    names = sorted(set(exports) | {n for n in namespace if not n.startswith("_")})

    def __getattr__(name: str):
        try:
            module_name = exports[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(module_name), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return names

    return __getattr__, __dir__
