"""polstd's Python API (re-exported by :mod:`polstd`): :class:`Catalog`, :func:`run_budget` and their
results.

The names are imported when first used: reading a star through :class:`Catalog` (``polstd star``) does not
load the budget (its PSF model imports scipy.special, 0.2 s).
"""

from polstd.lazy_names import lazy_names

_EXPORTS = {
    "run_budget": "polstd.api.budget",
    "Catalog": "polstd.api.catalog",
    "BudgetResult": "polstd.api.results",
    "StarView": "polstd.api.results",
    "VisibilityResult": "polstd.api.results",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_names(__name__, globals(), _EXPORTS)
