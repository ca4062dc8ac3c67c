"""Real data: K-free fits of Whittet et al. (1992) against its published Serkowski fits."""

import numpy as np
import pytest
from helpers import shared_file

from polstd.catalog.published_comparison import compare_whittet, summarize
from polstd.catalog.whittet import read_whittet1992
from polstd.errors import InputError
from polstd.polarimetry.band_designs import DesignFactory
from polstd.polarimetry.passbands import FilterLibrary
from polstd.polarimetry.spectra import KuruczGrid


@pytest.fixture(scope="module")
def comparisons():
    stars = read_whittet1992(shared_file("literature/whittet1992.csv"))
    factory = DesignFactory(FilterLibrary(), KuruczGrid(shared_file("spectra/kurucz91_logg45")))
    return compare_whittet(stars, factory, "free")


def test_reader_keeps_missing_values_missing():
    stars = {s.name: s for s in read_whittet1992(shared_file("literature/whittet1992.csv"))}
    assert len(stars) == 105
    first = stars["NGC 1333 No. 3"]
    assert first.ra_deg == pytest.approx(52.2937, abs=1e-3) and first.dec_deg == pytest.approx(
        31.3642, abs=1e-3
    )
    assert first.spectral_type is None and [b.band for b in first.bands] == [
        "U",
        "B",
        "V",
        "R",
        "I",
        "J",
        "H",
        "K",
    ]
    assert first.published["lambda_max_nm"] == pytest.approx(880.0)
    assert all(v is None for v in stars["HD 147343"].published.values())  # listed as 0.0 ± 0.0


def test_published_fits_are_reproduced(comparisons):
    summary = summarize(comparisons)
    assert summary["p_max"]["n"] >= 100
    for key in ("p_max", "lambda_max_nm", "K"):
        assert summary[key]["within_2sigma"] >= 0.95, key
    assert abs(summary["p_max"]["median_difference"]) < 0.05
    assert abs(summary["lambda_max_nm"]["median_difference"]) < 15.0
    assert abs(summary["K"]["median_difference"]) < 0.1


def test_outliers_rotate_in_position_angle(comparisons):
    outliers = [
        c for c in comparisons if max((abs(v) for v in c.pulls.values() if v is not None), default=0.0) >= 2
    ]
    assert outliers
    # The Serkowski model has one PA; the stars it cannot reproduce have PAs that rotate across the bands.
    assert all(c.pa_chi2_red > 4 for c in outliers)
    others = [c.pa_chi2_red for c in comparisons if c not in outliers]
    assert np.median(others) < 4


def test_bad_catalog_rows_name_file_and_line(tmp_path):
    text = shared_file("literature/whittet1992.csv").read_text().splitlines()
    header = text[0]
    bad = tmp_path / "bad.csv"
    row = text[1].split(",")
    row[1] = "not a ra"
    bad.write_text("\n".join([header, ",".join(row)]) + "\n")
    with pytest.raises(InputError, match=r"bad.csv:2: RA: unparseable right ascension"):
        read_whittet1992(bad)


def test_blackbody_and_kurucz_predictions_agree_to_half_a_percent():
    from polstd.catalog.published_comparison import spectrum_sensitivity

    library = FilterLibrary()
    kurucz = DesignFactory(library, KuruczGrid(shared_file("spectra/kurucz91_logg45")))
    rows = spectrum_sensitivity(kurucz, DesignFactory(library, None))
    assert len(rows) == 36
    worst = max(max(abs(r["d1_pct"]), abs(r["d4_pct"])) for r in rows)
    assert 0.01 < worst < 0.6  # real but small: well under typical prediction errors (2-5 %)


def test_v_only_band4_predictions_cover_the_all_band_ones():
    """Issue 10's coverage bar on Whittet (1992): the V-only Band 4 prediction (λmax and K from the prior)
    within 2σ of the all-band one for ≥ 80 % of the stars, within 3σ for ≥ 90 % (bench/report_coverage.py)."""
    from polstd.catalog.published_comparison import band4_coverage, coverage_fractions
    from polstd.polarimetry.serkowski import ADOPTED_PRIOR, DIFFUSE_ISM_PRIOR

    stars = read_whittet1992(shared_file("literature/whittet1992.csv"))
    factory = DesignFactory(FilterLibrary(), KuruczGrid(shared_file("spectra/kurucz91_logg45")))
    adopted = coverage_fractions(band4_coverage(stars, factory, ADOPTED_PRIOR))
    assert adopted["n"] >= 100
    assert adopted["within_2sigma"] >= 0.80 and adopted["within_3sigma"] >= 0.90
    # The diffuse-ISM dispersion (65 nm) is too narrow for this sample: the reason the adopted prior is wider.
    diffuse = coverage_fractions(band4_coverage(stars, factory, DIFFUSE_ISM_PRIOR))
    assert diffuse["within_2sigma"] < adopted["within_2sigma"] and diffuse["within_3sigma"] < 0.90
