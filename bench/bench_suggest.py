"""Benchmark of ``polstd set suggest`` (issue: calibration plans ... at catalog scale on Dask).

Pools (``--pool``, several allowed):

* ``heiles``: the real Heiles (2000) + Whittet et al. (1992) catalogs, ingested and fitted, cut to the CVZ
  (|β| > 54°), ``nd`` Band 1 (≈ 671 weak × 122 polarized, ≈ 5×10⁶ triplets) — target ≤ 60 s on 2 cores;
* ``synthetic``: ``tests/pool_generator.py`` with ``--weak`` × ``--polarized`` candidates (4,000 × 800:
  ≈ 1.3×10⁹ triplets) — target ≤ 30 min and ≤ 2 GB peak RSS;
* ``small``: the synthetic 50 × 150 pool of the earlier benchmark (558,750 triplets).

For each: the plan-objective ranking's time (screening, refinement, Monte Carlo of the best ``--confirm``), the
pairs pruned by the bound, the peak RSS of this process, and the rank correlation (Spearman) between the
screening and the Monte Carlo over the confirmed triplets (target ≥ 0.8), beside the common-date model of
earlier versions (``--common-date``: the baseline, run on the same pool when it has ≤ 2×10⁷ triplets) and its
own correlation.  The confirmation's own noise bounds what any screening can reach against it (the 50 best
of a catalog are often within a few hundredths of a pp), so both are also compared with an independent Monte
Carlo of ``--reference-n`` realizations (200,000; 0: none) of the same triplets.  ``--workers N`` runs the
screening and the confirmations on a local Dask cluster; ``--per-pair K`` sets how many confirmed triplets
may share a pair of polarized stars (0: no limit).
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from pool_generator import add_pool  # noqa: E402

from polstd.budget.plan_suggestion import spearman  # noqa: E402
from polstd.db import UnitOfWork, ensure_ready, make_engine, session_scope  # noqa: E402
from polstd.execution import executor_for  # noqa: E402
from polstd.services.candidate_selection import run_selection, save_selection  # noqa: E402
from polstd.services.catalog_ingest import ingest_catalog  # noqa: E402
from polstd.services.set_suggestion import suggest_sets  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
COMMON_DATE_LIMIT = 20_000_000


def peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2


def heiles_catalog(tmp: Path):
    """The real catalogs, ingested (which fits them), and the CVZ selection ``cvz``."""
    engine = make_engine(f"sqlite:///{tmp / 'heiles.sqlite'}")
    ensure_ready(engine)
    ingest_catalog(UnitOfWork(engine), "heiles2000", str(SHARED / "literature" / "heiles2000.csv"))
    ingest_catalog(UnitOfWork(engine), "whittet1992", str(SHARED / "literature" / "whittet1992.csv"))
    criteria = tmp / "cvz.toml"
    criteria.write_text('[[cut]]\nname = "ecliptic_latitude"\n')
    save_selection(UnitOfWork(engine), "cvz", run_selection(UnitOfWork(engine), criteria_file=str(criteria)))
    return engine, "nd", "cvz"


def synthetic_catalog(tmp: Path, weak: int, polarized: int):
    engine = make_engine(f"sqlite:///{tmp / 'pool.sqlite'}")
    ensure_ready(engine)
    with session_scope(engine) as session:
        add_pool(session, weak, polarized, selection="pool")
    return engine, "fpm", "pool"


def run(engine, scenario: str, selection: str, args, *, common_date: bool, executor=None) -> dict:
    start = time.perf_counter()
    result = suggest_sets(
        UnitOfWork(engine),
        scenario,
        1,
        selection=selection,
        confirm=args.confirm,
        top=min(10, args.confirm),
        realizations=args.n,
        common_date=common_date,
        **({} if common_date else {"reference_realizations": args.reference_n}),
        executor=executor,
        **({} if common_date or args.per_pair is None else {"per_pair": args.per_pair}),
        **({"max_triplets": COMMON_DATE_LIMIT} if common_date else {}),
    )
    # the reference Monte Carlo is the bench's check, not part of the suggestion: timed apart
    result["check_seconds"] = result.get("rank_correlation", {}).get("reference_seconds", 0.0)
    result["elapsed"] = time.perf_counter() - start - result["check_seconds"]
    return result


def report(label: str, result: dict) -> None:
    lines = result["all_confirmed"]
    if result["model"] == "plan":
        correlation = result["rank_correlation"]["screening_vs_monte_carlo"]
        first_order = result["rank_correlation"]["first_order_vs_monte_carlo"]
        extra = (
            f"pairs {result['pairs']:,}, pruned by the bound {result['pairs_pruned']:,}; "
            f"triplets scored {result['triplets_scored']:,}; refined {result['refined']:,}; "
            f"Spearman(screening, MC) over the {len(lines)} confirmed: {correlation:.3f} "
            f"(first-order stage alone {first_order:.2f}; target ≥ 0.8)"
        )
        if "screening_vs_reference" in result["rank_correlation"]:
            reference = result["rank_correlation"]
            extra += (
                f"; against an independent Monte Carlo of N = {reference['reference_realizations']:,}: "
                f"the screening {reference['screening_vs_reference']:.3f}, the confirmation (N = "
                f"{result['realizations']:,}) {reference['monte_carlo_vs_reference']:.3f} (the check: "
                f"{result['check_seconds']:.0f} s more)"
            )
    else:
        correlation = spearman([x["screening_rmse_pp"] for x in lines], [x["total_rmse_pp"] for x in lines])
        extra = f"Spearman(screening, MC) over the {len(lines)} confirmed: {correlation:.2f}"
    best = result["suggestions"][0]
    print(
        f"{label}: {result['pool']['weak']} weak × {result['pool']['polarized']} polarized, "
        f"{result['triplets']:,} triplets; screening {result['screening_seconds']:.1f} s, "
        f"{result['elapsed']:.1f} s in all; peak RSS {peak_rss_gb():.2f} GB; {extra}"
    )
    print(
        f"    best: {best['weak']} + {' + '.join(best['polarized'])}: {best['total_rmse_pp']:.3f} "
        f"± {best['total_rmse_se_pp']:.3f} pp (screening {best['screening_rmse_pp']:.3f} pp)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--pool", action="append", choices=("heiles", "synthetic", "small"))
    parser.add_argument("--weak", type=int, default=4000)
    parser.add_argument("--polarized", type=int, default=800)
    parser.add_argument("--confirm", type=int, default=50)
    parser.add_argument("-n", type=int, default=20_000, help="Monte Carlo realizations per run")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument(
        "--per-pair", type=int, default=None, help="confirmed triplets per pair [the default, 5]"
    )
    parser.add_argument(
        "--reference-n",
        type=int,
        default=200_000,
        help="realizations of the independent Monte Carlo the rankings are also checked against (0: none)",
    )
    parser.add_argument("--json", help="also write the plan-objective results (JSON) to this file prefix")
    args = parser.parse_args()
    for pool in args.pool or ["heiles"]:
        with tempfile.TemporaryDirectory() as tmp:
            if pool == "heiles":
                engine, scenario, selection = heiles_catalog(Path(tmp))
            elif pool == "small":
                engine, scenario, selection = synthetic_catalog(Path(tmp), 50, 150)
            else:
                engine, scenario, selection = synthetic_catalog(Path(tmp), args.weak, args.polarized)
            with executor_for(args.workers, None) as executor:
                plan = run(engine, scenario, selection, args, common_date=False, executor=executor)
            report(
                f"{pool} (plan objective{'' if args.workers is None else f', {args.workers} workers'})", plan
            )
            if args.json:
                Path(f"{args.json}-{pool}.json").write_text(json.dumps(plan))
            if plan["triplets"] <= COMMON_DATE_LIMIT:
                report(
                    f"{pool} (baseline: common date)",
                    run(engine, scenario, selection, args, common_date=True),
                )
            else:
                print(f"{pool} (baseline: common date): {plan['triplets']:,} triplets, refused above 2×10⁷")
            engine.dispose()


if __name__ == "__main__":
    main()
