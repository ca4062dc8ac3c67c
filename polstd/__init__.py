"""polstd: polarimetric standard stars for the Roman Coronagraph Instrument.

::

    import polstd
    cat = polstd.Catalog()                          # the default database, or Catalog("postgresql+psycopg://...")
    star = cat.star("HD 204827")                    # identifiers, SkyCoord, measurements (QTable), fit
    tab = cat.select(sample="faint", cls="polarized")   # QTable with units and a SkyCoord column
    res = cat.budget("fpm", band=1, n=100_000, seed=2026)   # = polstd budget fpm --band 1
    res.to_table(); res.to_dict(); res.plot(ax=ax)
    grid = cat.budget("fpm", band=1, target_pa_deg="all")    # over 12 target PAs: res.to_dict()["summary"]
    plan = cat.plan("fpm", band=1)                   # = polstd plan fpm --band 1; plan.to_dict()
    best = cat.suggest("nd", band=1, selection="cvz")   # = polstd set suggest; best.to_table()
    with polstd.DaskExecutor(workers=2) as ex:       # the same numbers on a Dask cluster
        cat.budget("fpm", band=1, executor=ex)
    polstd.run_budget([polstd.Calibrator(...), ...], band=1)  # no database at all

Conventions used throughout the package:

* polarization degrees at every public interface are in **percent** (budget results in percentage points of
  LPF); the Monte Carlo and model internals work in fractions and say so;
* angles are in degrees; position angles are measured east of north and reported in [0, 180);
* the instrument-frame position angle is ``theta' = theta - phi`` with ``phi`` the telescope roll angle;
* times are UTC (ISO strings end in ``Z``; ``Time`` objects carry their scale).

The names are imported when first used, so ``import polstd`` stays fast.
"""

from polstd.lazy_names import lazy_names

_EXPORTS = {
    "Catalog": "polstd.api.catalog",
    "run_budget": "polstd.api.budget",
    "BudgetResult": "polstd.api.results",
    "StarView": "polstd.api.results",
    "VisibilityResult": "polstd.api.results",
    "SuggestionResult": "polstd.api.results",
    "BudgetInputs": "polstd.budget.inputs",
    "Calibrator": "polstd.budget.inputs",
    "TargetGrid": "polstd.budget.targets",
    "DaskExecutor": "polstd.execution",
    "PolstdError": "polstd.errors",
    "InputError": "polstd.errors",
    "NotFoundError": "polstd.errors",
}

__version__: str  # read from the package metadata when first asked for (see __getattr__)

__all__ = ["__version__", *_EXPORTS]


def _installed_version() -> str:
    # importlib.metadata costs 20 ms: read when the version is first asked for, not at import.
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("polstd")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "0+unknown"


_exported, __dir__ = lazy_names(__name__, globals(), _EXPORTS)


def __getattr__(name: str):
    if name == "__version__":
        value = globals()["__version__"] = _installed_version()
        return value
    return _exported(name)
