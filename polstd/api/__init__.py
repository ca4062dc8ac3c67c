"""polstd's Python API (re-exported by :mod:`polstd`): :class:`Catalog`, :func:`run_budget` and their
results.

The names are imported when first used: reading a star through :class:`Catalog` (``polstd star``) does not
load the budget (its PSF model imports scipy.special, 0.2 s).
"""

from importlib import import_module

_EXPORTS = {
    "run_budget": "polstd.api.budget",
    "Catalog": "polstd.api.catalog",
    "BudgetResult": "polstd.api.results",
    "StarView": "polstd.api.results",
    "VisibilityResult": "polstd.api.results",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), name)
        globals()[name] = value  # resolved once: later lookups do not come here
        return value
    raise AttributeError(f"module 'polstd.api' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
