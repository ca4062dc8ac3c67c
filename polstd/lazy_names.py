"""Packages whose public names are imported when first used (PEP 562), so that importing a package stays
cheap: one implementation for :mod:`polstd`, :mod:`polstd.api` and :mod:`polstd.db`."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from importlib import import_module
from typing import Any


def lazy_names(
    package: str, namespace: dict[str, Any], exports: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module-level ``__getattr__`` and ``__dir__`` of ``package``: each name of ``exports`` (name →
    the module that defines it) is imported when first asked for, then kept in ``namespace`` (the package's
    ``globals()``), so that later lookups do not come back here."""

    def __getattr__(name: str) -> Any:
        if name in exports:
            value = namespace[name] = getattr(import_module(exports[name]), name)
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(namespace.get("__all__", ())) | set(exports))

    return __getattr__, __dir__
