"""The Python API in a dozen lines (README, "Python API"; run by tests/test_api.py).

Usage: ``python api_quickstart.py OUT.json [FIGURE.png]`` — the budget's JSON goes to OUT.json, the same
object that ``polstd budget fpm --band 1 --json`` prints for the same seed.
"""

import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from astropy.time import Time  # noqa: E402

import polstd  # noqa: E402

cat = polstd.Catalog()  # the default database, or Catalog("postgresql+psycopg://...")
star = cat.star("HD 98143")  # identifiers, SkyCoord, measurements (QTable), fit, predictions
print(star.name, star.coord.to_string("hmsdms"), star.predictions["band", "p", "p_err"], sep="\n")
tab = cat.select(sample="all", cls="polarized")  # QTable with units and a SkyCoord column
print(f"{len(tab)} polarized candidates; funnel: {[step['remaining'] for step in tab.meta['funnel']]}")
res = cat.budget("fpm", band=1, n=100_000, seed=2026)  # the same numbers as `polstd budget fpm --band 1`
print(res.to_table()["label", "rmse_pp", "bias_pp"])
fig, ax = plt.subplots(figsize=(9, 5), layout="constrained")  # room for the term labels and legend
res.plot(ax=ax)
vis = cat.visibility("fpm", observatory="roman", start=Time("2026-10-30", scale="utc"))
print(vis.windows)
given = polstd.run_budget(
    [
        polstd.Calibrator(c["star"], c["role"], c["p_pct"], c["p_err_pct"], c["pa_deg"], c["pa_err_deg"])
        for c in res.to_dict()["config"]["calibrators"]
    ],
    band=1,
    n=20_000,
    seed=2026,
)  # no database at all
print(f"from the values alone: {given.total_rmse:.2f}")

with open(sys.argv[1], "w") as out:
    json.dump(res.to_dict(), out)
if len(sys.argv) > 2:
    fig.savefig(sys.argv[2])
